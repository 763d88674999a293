"""Skill leaves, one per module; importing this package registers every manifest."""

from skills import (  # noqa: F401
    detect_obstacles,
    dock,
    ir_scan,
    follow_route,
    gas_check,
    navigate,
    recovery,
)
