"""The map frame's small geometry helpers (eva_missions.geometry): angle wrapping,
headings, yaw quaternions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from eva_missions.geometry import (
    angle_between,
    heading_to,
    quaternion_from_yaw,
    wrap_angle,
    wrap_angles,
    yaw_from_quaternion,
)

ANGLES = st.floats(min_value=-1e4, max_value=1e4, allow_nan=False)


@given(ANGLES)
def test_wrap_angle_is_in_range_and_keeps_the_direction(a: float) -> None:
    w = wrap_angle(a)
    assert -math.pi <= w < math.pi
    assert math.cos(w) == pytest.approx(math.cos(a), abs=1e-9)
    assert math.sin(w) == pytest.approx(math.sin(a), abs=1e-9)


def test_wrap_angle_examples() -> None:
    assert wrap_angle(0.0) == 0.0
    assert wrap_angle(0.5) == pytest.approx(0.5, abs=1e-15)
    assert wrap_angle(math.pi) == -math.pi  # pi is written -pi: one value per direction
    assert wrap_angle(-math.pi) == -math.pi
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(-3 * math.pi / 2) == pytest.approx(math.pi / 2)
    assert wrap_angle(7 * 2 * math.pi + 0.25) == pytest.approx(0.25)


@given(st.lists(ANGLES, max_size=20))
def test_wrap_angles_is_wrap_angle_per_element(angles: list[float]) -> None:
    wrapped = wrap_angles(np.array(angles, dtype=float))
    assert wrapped.shape == (len(angles),)
    assert wrapped.tolist() == [wrap_angle(a) for a in angles]


def test_wrap_angles_keeps_the_shape() -> None:
    grid = np.linspace(-10.0, 10.0, 12).reshape(3, 4)
    wrapped = wrap_angles(grid)
    assert wrapped.shape == (3, 4)
    assert np.all((wrapped >= -math.pi) & (wrapped < math.pi))
    assert float(wrap_angles(4.0)) == pytest.approx(4.0 - 2 * math.pi)


@given(ANGLES, ANGLES)
def test_angle_between_is_the_short_way_round(a: float, b: float) -> None:
    d = angle_between(a, b)
    assert 0.0 <= d <= math.pi
    assert d == pytest.approx(angle_between(b, a), abs=1e-9)


def test_angle_between_across_the_wrap() -> None:
    assert angle_between(math.pi - 0.1, -math.pi + 0.1) == pytest.approx(0.2)
    assert angle_between(0.0, math.pi) == pytest.approx(math.pi)
    assert angle_between(1.0, 1.0 + 4 * math.pi) == pytest.approx(0.0, abs=1e-12)


def test_heading_to() -> None:
    assert heading_to((1.0, 1.0), (2.0, 1.0)) == 0.0
    assert heading_to((1.0, 1.0), (1.0, 3.0)) == pytest.approx(math.pi / 2)
    assert heading_to((1.0, 1.0), (0.0, 1.0)) == pytest.approx(math.pi)
    assert heading_to((0.0, 0.0), (-1.0, -1.0)) == pytest.approx(-3 * math.pi / 4)
    assert heading_to((2.0, 2.0), (2.0, 2.0)) == 0.0


@given(st.floats(min_value=-math.pi, max_value=math.pi, exclude_max=True))
def test_quaternion_round_trip(yaw: float) -> None:
    x, y, z, w = quaternion_from_yaw(yaw)
    assert (x, y) == (0.0, 0.0)
    assert math.hypot(z, w) == pytest.approx(1.0)
    assert yaw_from_quaternion(x, y, z, w) == pytest.approx(yaw, abs=1e-9)


def test_yaw_from_quaternion_examples() -> None:
    assert yaw_from_quaternion(0.0, 0.0, 0.0, 1.0) == 0.0
    s = math.sqrt(0.5)
    assert yaw_from_quaternion(0.0, 0.0, s, s) == pytest.approx(math.pi / 2)
    assert yaw_from_quaternion(0.0, 0.0, 1.0, 0.0) == pytest.approx(math.pi)
    # A roll of 90 degrees about +x turns nothing about +z.
    assert yaw_from_quaternion(s, 0.0, 0.0, s) == pytest.approx(0.0)
