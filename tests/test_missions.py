"""The operating modes as missions, end to end on the embedded simulator (vg12)."""

from __future__ import annotations

import math
import shutil
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import ROOT, eva, read_json
from test_report_browser import _browse
from test_report_render import parse_html

from eva_missions.report.canvas import OBSTACLE_COLOUR, PATH_COLOUR
from eva_missions.report.map_image import render_map

OBSTACLE_WORLD = "worlds/vg12_obstacles/world.yaml"  # a box, a cylinder and a gas leak
INSPECTION_ROUTE = "route=[[1.0, -2.3], [2.75, -0.8], [3.5, 0.25], [4.8, -1.0]]"


def test_every_shipped_mission_validates() -> None:
    missions = sorted(str(p.relative_to(ROOT)) for p in (ROOT / "missions").glob("*.yaml"))
    assert len(missions) >= 8
    result = eva("validate", *missions)
    assert result.returncode == 0, result.stderr


@pytest.fixture(scope="module")
def inspection(tmp_path_factory: pytest.TempPathFactory) -> Path:
    report = tmp_path_factory.mktemp("inspection")
    result = eva(
        "run",
        "missions/obstacle_inspection.yaml",
        "--world",
        OBSTACLE_WORLD,
        "--report",
        str(report),
        "--param",
        INSPECTION_ROUTE,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    return report


def test_inspection_finds_photographs_and_circles_the_obstacles(inspection: Path) -> None:
    report = read_json(inspection / "report.json")
    truth = read_json(inspection / "sim_truth.json")
    assert report["status"] == "SUCCESS" and truth["collisions"] == 0
    found = report["obstacles"]
    assert len(found) == 2
    for obstacle in truth["obstacles"]:
        nearest = min(found, key=lambda o: math.dist((o["x"], o["y"]), obstacle["center"]))
        assert math.dist((nearest["x"], nearest["y"]), obstacle["center"]) < 0.1
        photo = inspection / nearest["photo"]
        assert photo.is_file() and cv2.imread(str(photo)) is not None
    circled = [e for e in report["events"] if e["type"] == "circled"]
    assert len(circled) == 1  # only the box is larger than circle_above (0.35 m)
    assert report["checkpoints"]["skipped"] == []


def test_inspection_map_png_shows_the_path_and_markers_where_the_report_says(
    inspection: Path, tmp_path: Path
) -> None:
    run = _copy_of(inspection, tmp_path)  # render_map writes map.png: not into the shared run
    report = read_json(run / "report.json")
    info = render_map(report, run)
    image = cv2.imread(str(info.image_path))
    for obstacle in report["obstacles"]:
        px, py = info.obstacle_pixels[str(obstacle["id"])]
        assert tuple(image[py, px]) == OBSTACLE_COLOUR
        assert (px, py) == info.canvas.world_to_pixel(obstacle["x"], obstacle["y"])
    path = info.path_pixels
    on_path = [tuple(image[y, x]) == PATH_COLOUR for x, y in path[len(path) // 4 :: 10]]
    assert np.mean(on_path) > 0.6


def test_inspection_report_opens_in_chromium_with_two_markers_and_photos(
    inspection: Path, tmp_path: Path
) -> None:
    result = _browse(inspection / "report.html", tmp_path / "profile", "--dump-dom")
    assert result.returncode == 0, result.stderr[-2000:]
    doc = parse_html(result.stdout)
    assert len(doc.with_class("obstacle")) == 2
    photos = doc.with_class("obstacle-photo")
    assert len(photos) == 2 and all(a.get("data-loaded") == "yes" for _, a in photos)


def test_gas_survey_locates_the_leak(tmp_path: Path) -> None:
    result = eva(
        "run",
        "missions/gas_survey.yaml",
        "--world",
        OBSTACLE_WORLD,
        "--report",
        str(tmp_path),
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    gas = read_json(tmp_path / "report.json")["gas"]
    leak = read_json(tmp_path / "sim_truth.json")["gas_leaks"][0]["center"]
    source = gas["map"]["source"]
    assert math.dist((source["x"], source["y"]), leak) <= 0.3
    assert math.dist((gas["ir_leak"]["x"], gas["ir_leak"]["y"]), leak) <= 0.3
    assert gas["map"]["n_readings"] > 50 and len(gas["ir_observations"]) >= 2
    assert (tmp_path / "heatmap.png").is_file()


def test_gas_survey_takes_goals_sent_while_it_runs(tmp_path: Path, eva_run) -> None:
    run = eva_run(
        "missions/gas_survey.yaml",
        "--param",
        "goals=[[-0.3, 0.5]]",
        "--param",
        "idle_s=15",
        report=tmp_path,
    )
    assert run.wait_for("goto_queue", 90)
    assert eva("goto", "0.5", "-0.9", "--connect", run.control).returncode == 0
    returncode, stderr = run.finish()
    assert returncode == 0, stderr
    events = read_json(tmp_path / "report.json")["events"]
    reached = [e for e in events if e["type"] == "goto_reached"]
    assert reached and reached[0]["detail"]["goal"] == [0.5, -0.9]


def test_teleop_mission_saves_frames_on_request(tmp_path: Path, eva_run) -> None:
    run = eva_run("missions/teleop.yaml", "--param", "duration=20", report=tmp_path, speed="2")
    assert run.wait_for("save_frames")
    for _ in range(2):
        assert eva("capture", "--connect", run.control).returncode == 0
        time.sleep(0.5)
    returncode, stderr = run.finish(60)
    assert returncode == 0, stderr
    frames = read_json(tmp_path / "report.json")["frames"]
    assert len(frames) == 2
    assert all(cv2.imread(str(tmp_path / f["file"])) is not None for f in frames)


def test_patrol_docks_and_charges_on_low_battery_then_goes_on(tmp_path: Path) -> None:
    world = tmp_path / "world.yaml"
    world.write_text(
        Path(ROOT / OBSTACLE_WORLD)
        .read_text()
        .replace("map: ../vg12/map.yaml", f"map: {ROOT}/worlds/vg12/map.yaml")
        .replace(
            "robot: {start: [0.0, 0.0, 0.0]}", "robot: {start: [0.0, 0.0, 0.0], battery: 0.202}"
        )
    )
    result = eva(
        "run",
        "missions/patrol.yaml",
        "--world",
        str(world),
        "--report",
        str(tmp_path / "r"),
        "--param",
        "laps=1",
        "--param",
        "charge_to=0.23",
        "--param",
        "route=[[1.0, -2.3], [0, 0]]",
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    events = read_json(tmp_path / "r" / "report.json")["events"]
    kinds = [e["type"] for e in events]
    assert "guard_preempt" in kinds and "charged" in kinds
    assert kinds.index("charged") < kinds.index("guard_done") < kinds.index("mission_end")
    charged = next(e for e in events if e["type"] == "charged")
    assert charged["detail"]["battery"] >= 0.23
    reached = [e["detail"]["index"] for e in events if e["type"] == "checkpoint_reached"]
    assert reached == [0, 1]  # the lap went on after charging


def test_patrol_returns_to_the_dock_when_the_operator_is_silent(tmp_path: Path) -> None:
    result = eva(
        "run",
        "missions/patrol.yaml",
        "--report",
        str(tmp_path),
        "--param",
        "laps=1",
        "--param",
        "comms_timeout=10",
        "--max-time",
        "120",
        timeout=300,
    )
    assert result.returncode == 1  # held at the dock until contact returns: the time limit
    report = read_json(tmp_path / "report.json")
    preempts = [e for e in report["events"] if e["type"] == "guard_preempt"]
    assert preempts and 10.0 <= preempts[0]["t"] <= 12.0
    dock = report["world"]["dock"]
    assert math.dist(report["final_pose"][:2], dock[:2]) < 0.2


def _copy_of(run: Path, tmp_path: Path) -> Path:
    """A private copy of the module's run, for a test that writes into it (the other tests
    read the shared one and must see it as the mission left it)."""
    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    return copy


def test_eva_report_re_renders_a_run(inspection: Path, tmp_path: Path) -> None:
    run = _copy_of(inspection, tmp_path)
    page = run / "report.html"
    page.unlink()
    result = eva("report", str(run))
    assert result.returncode == 0, result.stderr
    assert page.is_file() and "data:image/png;base64," in page.read_text()
    assert (inspection / "report.html").is_file()  # the shared run is untouched
    missing = eva("report", str(run / "nowhere"))
    assert missing.returncode == 2 and len(missing.stderr.strip().splitlines()) == 1
