"""The constant-twist arc that the controller, the circling activity and the LiDAR share."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_backend.kinematics import STRAIGHT_BELOW, hold_twist


def test_no_turn_is_a_straight_line_along_the_heading() -> None:
    x, y, yaw = hold_twist(1.0, 2.0, math.pi / 2, 0.5, 0.0, np.array([0.0, 2.0]))
    np.testing.assert_allclose(x, [1.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(y, [2.0, 3.0])
    np.testing.assert_allclose(yaw, [math.pi / 2] * 2)


def test_a_whole_turn_comes_back_round_a_circle_of_radius_v_over_w() -> None:
    v, w = 0.2, 0.5
    times = np.linspace(0.0, 2 * math.pi / w, 50)
    x, y, yaw = hold_twist(0.0, 0.0, 0.0, v, w, times)
    centre = (0.0, v / w)  # to the left of a robot facing +x that turns left
    np.testing.assert_allclose(np.hypot(x - centre[0], y - centre[1]), v / w)
    assert (x[-1], y[-1]) == pytest.approx((0.0, 0.0), abs=1e-12)
    assert yaw[-1] == pytest.approx(2 * math.pi)


def test_negative_times_run_the_twist_backwards() -> None:
    pose, v, w = (0.3, -0.4, 1.0), 0.25, -0.8
    x, y, yaw = hold_twist(*pose, v, w, np.array([-0.7]))
    back = hold_twist(float(x[0]), float(y[0]), float(yaw[0]), v, w, np.array([0.7]))
    assert [float(a[0]) for a in back] == pytest.approx(list(pose), abs=1e-12)


def test_the_arc_agrees_with_small_steps_of_the_simulated_body() -> None:
    """Midpoint steps of 1 ms (the body's integration) converge to the exact arc: each
    chord is short of its arc by about (w dt)^2 / 24 of a step, 1e-8 m over the run."""
    v, w, t = 0.26, 0.9, 1.5
    x, y, yaw = 0.0, 0.0, 0.2
    for _ in range(1500):
        mid = yaw + 0.5 * w * 0.001
        x, y, yaw = x + v * 0.001 * math.cos(mid), y + v * 0.001 * math.sin(mid), yaw + w * 0.001
    ex, ey, eyaw = hold_twist(0.0, 0.0, 0.2, v, w, np.array([t]))
    assert (float(ex[0]), float(ey[0]), float(eyaw[0])) == pytest.approx((x, y, yaw), abs=1e-7)


def test_the_straight_and_the_arc_formulas_meet_at_the_threshold() -> None:
    times = np.array([1.0])
    below = hold_twist(0.0, 0.0, 0.4, 0.26, STRAIGHT_BELOW * 0.999, times)
    above = hold_twist(0.0, 0.0, 0.4, 0.26, STRAIGHT_BELOW * 1.001, times)
    for a, b in zip(below, above, strict=True):
        assert float(a[0]) == pytest.approx(float(b[0]), abs=1e-6)
