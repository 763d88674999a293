"""ROS 1 message conversions of the bridge, on small stand-ins for the messages (the
end-to-end tests cover them on real ROS messages; these pin the encodings the ROS
simulator does not publish)."""

from __future__ import annotations

import math
from types import SimpleNamespace as NS

import cv2
import numpy as np
import pytest

from eva_missions.geometry import quaternion_from_yaw
from eva_missions.gridmap import FREE, OCCUPIED, UNKNOWN, GridMap
from eva_ros1 import convert

IMAGE = np.arange(4 * 5 * 3, dtype=np.uint8).reshape(4, 5, 3)


def _image(encoding: str, pixels: np.ndarray, pad: int = 0) -> NS:
    h, w = pixels.shape[:2]
    rows = pixels.reshape(h, -1)
    rows = np.hstack([rows, np.zeros((h, pad), np.uint8)])
    return NS(encoding=encoding, height=h, width=w, step=rows.shape[1], data=rows.tobytes())


def test_raw_images_in_every_supported_encoding_become_rgb() -> None:
    assert np.array_equal(convert.rgb_of_image(_image("rgb8", IMAGE, pad=3)), IMAGE)
    assert np.array_equal(convert.rgb_of_image(_image("bgr8", IMAGE[:, :, ::-1].copy())), IMAGE)
    rgba = np.dstack([IMAGE, np.full(IMAGE.shape[:2], 255, np.uint8)])
    assert np.array_equal(convert.rgb_of_image(_image("rgba8", rgba)), IMAGE)
    bgra = np.dstack([IMAGE[:, :, ::-1], np.full(IMAGE.shape[:2], 255, np.uint8)])
    assert np.array_equal(convert.rgb_of_image(_image("bgra8", bgra)), IMAGE)
    mono = convert.rgb_of_image(_image("mono8", IMAGE[:, :, 0].copy()))
    assert mono.shape == IMAGE.shape and np.array_equal(mono[:, :, 2], IMAGE[:, :, 0])
    with pytest.raises(ValueError, match="16UC1"):
        convert.rgb_of_image(_image("16UC1", IMAGE))


def test_compressed_images_decode_to_rgb() -> None:
    ok, png = cv2.imencode(".png", IMAGE[:, :, ::-1])
    assert ok
    msg = NS(format="rgb8; png compressed bgr8", data=png.tobytes())
    assert np.array_equal(convert.rgb_of_compressed(msg), IMAGE)
    with pytest.raises(ValueError, match="cannot decode"):
        convert.rgb_of_compressed(NS(format="jpeg", data=b"not an image"))


def test_occupancy_grid_round_trip_and_thresholds() -> None:
    grid = np.array([[FREE, OCCUPIED, UNKNOWN], [FREE, FREE, OCCUPIED]], np.int8)
    data = convert.occupancy_data(GridMap(grid, 0.05, (-1.0, 2.0)))
    assert data == [0, 100, -1, 0, 0, 100]  # row-major from the bottom row, as map_server
    origin = NS(position=NS(x=-1.0, y=2.0), orientation=NS(x=0.0, y=0.0, z=0.0, w=1.0))
    info = NS(resolution=0.05, width=3, height=2, origin=origin)
    back = convert.grid_of(NS(info=info, data=[0, 100, -1, 10, 50, 65]))
    assert back.origin == (-1.0, 2.0) and back.resolution == 0.05
    # 10 is free, 50 (neither free nor occupied) counts as unknown, 65 is occupied
    assert back.grid.tolist() == [[FREE, OCCUPIED, UNKNOWN], [FREE, UNKNOWN, OCCUPIED]]
    rotated = NS(position=origin.position, orientation=NS(x=0.0, y=0.0, z=0.38, w=0.92))
    with pytest.raises(ValueError, match="rotated"):
        convert.grid_of(NS(info=NS(**{**info.__dict__, "origin": rotated}), data=[0] * 6))


def test_pose_covariance_blocks_and_yaw() -> None:
    cov3 = np.array([[0.04, 0.01, 0.002], [0.01, 0.09, 0.003], [0.002, 0.003, 0.01]])
    cov6 = convert.covariance6(cov3)
    assert len(cov6) == 36 and cov6[35] == 0.01 and cov6[5] == 0.002 and cov6[14] == 0.0
    assert np.allclose(np.array(convert.covariance3(cov6)).reshape(3, 3), cov3)
    for yaw in (-3.0, -0.5, 0.0, 1.2, 3.1):
        x, y, z, w = quaternion_from_yaw(yaw)
        assert math.isclose(convert.yaw_of(NS(x=x, y=y, z=z, w=w)), yaw, abs_tol=1e-9)


def test_scan_ranges_mark_every_non_return_inf() -> None:
    msg = NS(ranges=[0.5, float("nan"), 0.05, 4.0, float("inf"), 1.0], range_min=0.12,
             range_max=3.5)  # fmt: skip
    ranges = convert.scan_ranges(msg)
    assert ranges[0] == 0.5 and ranges[5] == 1.0
    assert np.isinf(ranges[[1, 2, 3, 4]]).all()


def _scan(t: float) -> NS:
    return NS(header=NS(stamp=NS(to_sec=lambda: t, t=t)))


def test_a_scan_is_placed_only_at_the_pose_of_its_own_stamp() -> None:
    """tf known up to t=1.0: the scans at 0.9 and 1.0 get their own poses; the one at
    1.2 waits for tf (younger than 0.5 s); the one at 0.3, for which tf has none (before
    localisation), is dropped rather than drawn at another pose."""
    poses = {0.9: "pose@0.9", 1.0: "pose@1.0"}
    placed, waiting = convert.pair_scans_with_poses(
        [_scan(0.3), _scan(0.9), _scan(1.0), _scan(1.2)],
        lambda stamp: poses.get(stamp.t),
        now=1.25,
        wait_s=0.5,
    )
    assert [(m.header.stamp.t, tf) for m, tf in placed] == [(0.9, "pose@0.9"), (1.0, "pose@1.0")]
    assert [m.header.stamp.t for m in waiting] == [1.2]
    # Past the wait, a scan still without tf is dropped too.
    placed, waiting = convert.pair_scans_with_poses(
        waiting, lambda stamp: None, now=1.8, wait_s=0.5
    )
    assert placed == [] and waiting == []
