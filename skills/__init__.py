"""Skill leaves, one per module; importing this package registers every manifest."""

from skills import (  # noqa: F401
    circle_obstacle,
    detect_obstacles,
    dock,
    follow_route,
    gas_check,
    ir_scan,
    navigate,
    photograph,
    recovery,
)
