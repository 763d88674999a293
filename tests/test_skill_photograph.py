"""``photograph`` and the backend's ``view_poses``: fit in known free space, line of sight,
ranking by path length; end to end against the real simulator process over zenoh."""

from __future__ import annotations

import math
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import ROOT, eva, read_json, write_world

from eva_missions.gridmap import GridMap
from sim_backend.costmap import Costmap
from sim_backend.planner import plan
from sim_backend.viewpoints import line_of_sight, view_candidates

# North of the interior wall (y about -0.15..-0.4 for x in 0.8..3.2) the robot starts;
# the box is south of it, so the nearest candidates (straight line) look into the wall.
START = (2.0, 0.35, 0.0)
BOX = (2.0, -0.8)
WALL_SOUTH_FACE_Y = -0.4
WORLD = f"""
map: map.yaml
robot: {{start: [{START[0]}, {START[1]}, {START[2]}]}}
obstacles:
  - {{shape: box, center: [{BOX[0]}, {BOX[1]}], size: [0.4, 0.4], height: 0.4,
     color: [200, 30, 30]}}
"""
BEHIND_WEST_WALL = (-1.3, -1.5)  # outside the room: every candidate is unknown or blind


@pytest.fixture(scope="module")
def costmap() -> Costmap:
    return Costmap(GridMap.load(ROOT / "worlds" / "vg12" / "map.yaml"))


def _candidates(costmap: Costmap, target: tuple[float, float], **kw) -> list[dict]:
    return view_candidates(costmap, lambda s, g: plan(costmap, s, g), START, target, **kw)


def test_candidates_rank_by_path_length_and_need_line_of_sight(costmap: Costmap) -> None:
    found = _candidates(costmap, BOX, radius=1.0, n=10)
    assert len(found) == 10
    fitting = [c for c in found if c["fits"]]
    nearest = min(fitting, key=lambda c: math.dist(c["pose"][:2], START[:2]))
    assert nearest["pose"][1] > WALL_SOUTH_FACE_Y and not nearest["line_of_sight"]
    best = found[0]
    assert best["fits"] and best["line_of_sight"] and best["pose"][1] < WALL_SOUTH_FACE_Y
    usable = [c for c in found if c["fits"] and c["line_of_sight"] and c["path_length"]]
    assert [c["path_length"] for c in usable] == sorted(c["path_length"] for c in usable)
    # path length, not straight line: the path goes round the wall's west end
    assert best["path_length"] > math.dist(best["pose"][:2], START[:2]) + 0.5
    # each candidate faces the target
    for c in found:
        x, y, yaw = c["pose"]
        assert abs(math.remainder(math.atan2(BOX[1] - y, BOX[0] - x) - yaw, 2 * math.pi)) < 1e-3


def test_newly_seen_obstacle_and_unknown_space_are_not_free(costmap: Costmap) -> None:
    best = _candidates(costmap, BOX)[0]
    cm = Costmap(costmap.map)
    ix, iy = cm.world_to_cell(best["pose"][0], best["pose"][1])
    cm.mark_cells(np.array([ix]), np.array([iy]))  # a new obstacle where the best one stood
    again = view_candidates(cm, lambda s, g: plan(cm, s, g), START, BOX)
    moved = next(c for c in again if c["pose"] == best["pose"])
    assert not moved["fits"] and again[0]["pose"] != best["pose"]
    hidden = _candidates(costmap, BEHIND_WEST_WALL)
    assert not any(c["fits"] and c["line_of_sight"] for c in hidden)
    assert line_of_sight(costmap, (1.0, -1.0), BOX, 0.33)
    assert not line_of_sight(costmap, (2.0, 0.35), BOX, 0.33)  # through the wall


def _mission(path: Path, target: tuple[float, float]) -> Path:
    path.write_text(
        "mission: photo\nroot:\n  sequence:\n"
        f"    - photograph: {{target: [{target[0]}, {target[1]}], radius: 1.0, output: shot}}\n"
    )
    return path


def test_hidden_obstacle_is_photographed_from_a_pose_that_sees_it(tmp_path: Path) -> None:
    world = write_world(tmp_path / "world", WORLD)
    report_dir = tmp_path / "r"
    result = eva(
        "run",
        str(_mission(tmp_path / "m.yaml", BOX)),
        "--world",
        str(world),
        "--report",
        str(report_dir),
        "--seed",
        "1",
        timeout=60,
    )
    assert result.returncode == 0, result.stderr
    report = read_json(report_dir / "report.json")
    assert report["status"] == "SUCCESS"
    assert read_json(report_dir / "sim_truth.json")["collisions"] == 0
    photo = next(e for e in report["events"] if e["type"] == "photo")["detail"]
    x, y, yaw = photo["pose"]
    assert y < WALL_SOUTH_FACE_Y  # it went round the wall rather than shoot through it
    assert abs(math.dist((x, y), BOX) - 1.0) < 0.15
    image = cv2.imread(str(report_dir / photo["photo"]), cv2.IMREAD_COLOR)
    assert image is not None and image.shape == (240, 320, 3)
    b, g, r = image[80:140, 140:180].reshape(-1, 3).mean(axis=0)
    assert r > 150 and g < 80 and b < 80, (r, g, b)


def test_target_that_no_candidate_sees_fails_with_no_view(tmp_path: Path) -> None:
    world = write_world(tmp_path / "world", WORLD)
    result = eva(
        "run",
        str(_mission(tmp_path / "m.yaml", BEHIND_WEST_WALL)),
        "--world",
        str(world),
        "--report",
        str(tmp_path / "r"),
        timeout=60,
    )
    assert result.returncode == 1, result.stderr
    report = read_json(tmp_path / "r" / "report.json")
    assert report["reason"] == "no_view"
    assert not (tmp_path / "r" / "photos").exists()
    assert read_json(tmp_path / "r" / "sim_truth.json")["distance_m"] < 0.01


def test_a_target_far_off_the_map_has_no_sight_at_once(costmap: Costmap) -> None:
    # A mission (or an ISAR task) can name any finite target: sampling the segment to
    # 1e6 m took gigabytes. Off the map there is no sight, found from the ends.
    from skills.capture import line_of_sight as capture_sight

    for target in ((1.0e6, 1.0), (1.0, -1.0e300), (40.0, 0.0)):
        started = time.perf_counter()
        assert not line_of_sight(costmap, (1.0, -1.0), target, 0.33)
        assert not capture_sight(costmap.map, (1.0, -1.0), target, 0.33)
        assert time.perf_counter() - started < 0.5
    assert capture_sight(costmap.map, (1.0, -1.0), BOX, 0.33)  # on the map it still looks
