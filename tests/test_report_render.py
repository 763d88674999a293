"""Tests of the report renderer: map.png / heatmap.png drawing, report.html, ``eva report``.

A synthetic report (the vg12 map, a path from (0, 0) to (2.75, -0.8), two obstacles with
outlines and photos, a Kernel DM+V gas map with a source estimate, a skipped checkpoint)
is rendered, and the pictures are checked pixel by pixel where the report says things are.
"""

from __future__ import annotations

import json
import math
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from eva_missions.gridmap import GridMap
from eva_missions.perception.gas_map import GasMapParams, KernelDMV
from eva_missions.report.canvas import (
    DOCK_COLOUR,
    FREE_COLOUR,
    IR_COLOUR,
    OBSTACLE_COLOUR,
    OCCUPIED_COLOUR,
    PATH_COLOUR,
    SKIPPED_COLOUR,
    SOURCE_COLOUR,
    START_COLOUR,
)
from eva_missions.report.commands import report_command
from eva_missions.report.heatmap import render_heatmap
from eva_missions.report.html import write_html_report
from eva_missions.report.map_image import render_map

ROOT = Path(__file__).resolve().parent.parent
VG12_MAP = ROOT / "worlds" / "vg12" / "map.yaml"
LEAK = (-1.5, 1.0)
INJECTED = '<script>alert("x")</script>'
OBSTACLES = {"obs-1": (1.8, 0.35, 0.31), "obs-2": (3.6, -1.6, 0.2)}


def _photo(path: Path, colour: tuple[int, int, int]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    img = np.full((240, 320, 3), (200, 200, 200), np.uint8)
    cv2.rectangle(img, (110, 70), (210, 190), colour, -1)
    cv2.imwrite(str(path), img)


def _gas(directory: Path) -> dict[str, Any]:
    """A Kernel DM+V map of the brief's leak from a seeded lawnmower survey."""
    rng = np.random.default_rng(3)
    xs, ys = np.meshgrid(np.arange(-1.4, 1.6, 0.1), np.arange(-0.4, 2.8, 0.4))
    xy = np.column_stack([xs.ravel(), ys.ravel()])
    d = np.hypot(xy[:, 0] - LEAK[0], xy[:, 1] - LEAK[1])
    values = np.clip(
        np.where(d <= 2.0, 50.0 * (2.0 - d), 0.0) + rng.normal(0, 0.5, len(d)), 0, None
    )
    dmv = KernelDMV((-1.7, 5.55, -2.85, 3.0), GasMapParams(kernel_width=0.3))
    dmv.add_many(xy, values)
    gas_map = dmv.compute()
    np.save(directory / "heatmap_data.npy", gas_map.mean.astype(np.float32))
    record = gas_map.to_record()
    record["heatmap"] = "heatmap_data.npy"
    return {
        "map": record,
        "readings": [[float(x), float(y), float(v)] for (x, y), v in zip(xy, values, strict=True)],
        "ir_leak": {"x": -1.3, "y": 1.25, "cov": [[0.02, 0.005], [0.005, 0.01]], "n": 2},
        "detectors": [{"id": "gd-1", "position": [0.15, 0.84], "level": 17.4}],
    }


def _events() -> list[dict[str, Any]]:
    events = [
        {"t": 0.0, "type": "mission_start", "node": "mission", "detail": {}},
        {"t": 0.1, "type": "skill_start", "node": "route", "detail": {"n": 3}},
    ]
    events += [
        {
            "t": 1.0 + i,
            "type": "status",
            "node": "route",
            "detail": {"checkpoint": i % 3, "pose": [0.1 * i, 0.0]},
        }
        for i in range(20)
    ]
    events += [
        {"t": 21.0, "type": "alarm", "node": "gas", "detail": {"detector": "gd-1"}},
        {
            "t": 30.5,
            "type": "skill_failure",
            "node": "route",
            "detail": {"reason": "checkpoint (4.00, -2.35) blocked by obs-2"},
        },
        {
            "t": 30.6,
            "type": "skill_end",
            "node": "route",
            "detail": {"outcome": "FAILURE", "reason": "1 checkpoint skipped"},
        },
        {"t": 31.0, "type": "mission_end", "node": "mission", "detail": {"status": "FAILURE"}},
    ]
    return events


def synthetic_report(directory: Path) -> dict[str, Any]:
    """Write photos and the gas grid into ``directory``; return the report dict."""
    # (0, 0) -> (0.5, -1.0) -> (2.75, -0.8): round the wall block at y = -0.35.
    x = np.concatenate([np.linspace(0.0, 0.5, 20), np.linspace(0.5, 2.75, 41)[1:]])
    y = np.concatenate([np.linspace(0.0, -1.0, 20), np.linspace(-1.0, -0.8, 41)[1:]])
    t = np.linspace(0.0, 30.0, len(x))
    yaw = math.atan2(0.2, 2.25)
    obstacles = []
    for i, (ident, (ox, oy, size)) in enumerate(OBSTACLES.items()):
        h = size / 2
        outline = [[ox - h, oy - h], [ox + h, oy - h], [ox + h, oy + h], [ox - h, oy + h]]
        _photo(directory / "photos" / f"{ident}.png", (40 * i, 60, 200))
        obstacles.append(
            {
                "id": ident,
                "x": ox,
                "y": oy,
                "size": size,
                "outline": outline,
                "photo": f"photos/{ident}.png",
                "scans": 12 + i,
                "confidence": 0.9,
            }
        )
    return {
        "version": 1,
        "mission": f"inspect {INJECTED}",
        "status": "FAILURE",
        "reason": "route: 1 checkpoint skipped",
        "sim_time_s": 31.0,
        "wall_time_s": 4.2,
        "distance_m": round(math.hypot(0.5, 1.0) + math.hypot(2.25, 0.2), 3),
        "final_pose": [2.75, -0.8, yaw],
        "path": [[float(a), float(b), float(c), yaw] for a, b, c in zip(t, x, y, strict=True)],
        "world": {
            "world": "vg12",
            "map": str(VG12_MAP),
            "start": [0.0, 0.0, 0.0],
            "dock": [-0.5, 2.4, 0.0],
            "gas_detectors": [{"id": "gd-1", "position": [0.15, 0.84]}],
        },
        "events": _events(),
        "obstacles": obstacles,
        "checkpoints": {
            "visited": [[1.0, -2.3], [2.75, -0.8]],
            "skipped": [{"point": [4.0, -2.35], "reason": "blocked by obs-2"}],
        },
        "gas": _gas(directory),
        "alarms": [
            {
                "detector": "gd-1",
                "raised_at": 21.0,
                "level": 17.9,
                "outcome": "dismissed",
                "measured_level": 16.8,
                "response_time_s": 24.5,
            }
        ],
    }


def write_synthetic_run(directory: Path) -> tuple[dict[str, Any], Path]:
    """A report directory with report.json and its rendered page; (report, html path)."""
    directory.mkdir(parents=True, exist_ok=True)
    report = synthetic_report(directory)
    (directory / "report.json").write_text(json.dumps(report))
    return report, write_html_report(directory, report)


class _Elements(HTMLParser):
    """Collects (tag, attributes) of every start tag."""

    def __init__(self) -> None:
        super().__init__()
        self.elements: list[tuple[str, dict[str, str]]] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.elements.append((tag, {k: v or "" for k, v in attrs}))

    def with_class(self, name: str) -> list[tuple[str, dict[str, str]]]:
        return [e for e in self.elements if name in e[1].get("class", "").split()]


def parse_html(text: str) -> _Elements:
    parser = _Elements()
    parser.feed(text)
    return parser


def _colour(img: np.ndarray, px: tuple[int, int]) -> tuple[int, int, int]:
    return tuple(int(v) for v in img[px[1], px[0]])


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], Path]:
    return write_synthetic_run(tmp_path_factory.mktemp("report"))


def test_files_written(run: tuple[dict[str, Any], Path]) -> None:
    _, page = run
    for name in ("report.html", "map.png", "heatmap.png"):
        assert (page.parent / name).stat().st_size > 1000, name
    height, width = cv2.imread(str(page.parent / "map.png")).shape[:2]
    # 7.25 m known area + 2 x 0.3 m margin at 160 px/m, plus the frame.
    assert 1250 <= width <= 1400 and 900 <= height <= 1300


def test_map_draws_path_and_obstacles_where_the_report_says(tmp_path: Path) -> None:
    report = synthetic_report(tmp_path)
    info = render_map(report, tmp_path)
    img = cv2.imread(str(info.image_path))
    canvas = info.canvas
    assert tuple(info.path_pixels[0]) == canvas.world_to_pixel(0.0, 0.0)
    assert tuple(info.path_pixels[-1]) == canvas.world_to_pixel(2.75, -0.8)
    on_path = [_colour(img, tuple(p)) == PATH_COLOUR for p in info.path_pixels]
    # Start / final markers sit on the path's ends; everything else shows the path.
    assert np.mean(on_path) >= 0.85, np.mean(on_path)
    assert len(info.path_pixels) >= 20
    assert _colour(img, canvas.world_to_pixel(4.5, 2.0)) != PATH_COLOUR
    assert set(info.obstacle_pixels) == set(OBSTACLES)
    for ident, (x, y, _) in OBSTACLES.items():
        assert info.obstacle_pixels[ident] == canvas.world_to_pixel(x, y)
        assert _colour(img, info.obstacle_pixels[ident]) == OBSTACLE_COLOUR
    (skipped,) = info.checkpoint_pixels["skipped"]
    assert skipped == canvas.world_to_pixel(4.0, -2.35)
    assert _colour(img, skipped) == SKIPPED_COLOUR
    assert _colour(img, info.start_pixel) == START_COLOUR
    assert _colour(img, info.dock_pixel) == DOCK_COLOUR


def test_map_background_is_the_map_the_right_way_up(tmp_path: Path) -> None:
    report = synthetic_report(tmp_path)
    info = render_map(report, tmp_path)
    img = cv2.imread(str(info.image_path))
    gridmap = GridMap.load(VG12_MAP)
    iy, ix = np.nonzero(gridmap.occupied)
    xs, ys = gridmap.cell_to_world(ix, iy)
    pixels = info.canvas.world_to_pixels(np.column_stack([xs, ys]))
    colours = img[pixels[:, 1], pixels[:, 0]]
    wall = np.all(colours == OCCUPIED_COLOUR, axis=1)
    # Markers and labels cover a few walls; a flipped or shifted map would match ~10 %.
    assert wall.mean() > 0.9, wall.mean()
    scale = info.canvas.px_per_m
    assert scale == pytest.approx(160.0)


def test_map_fallback_to_repository_world(tmp_path: Path) -> None:
    report = synthetic_report(tmp_path)
    report["world"]["map"] = "/nonexistent/map.yaml"
    info = render_map(report, tmp_path)
    assert np.any(np.all(info.canvas.plot == OCCUPIED_COLOUR, axis=2))
    report["world"] = {"world": "../vg12"}  # not a plain world name: no map, still drawn
    info = render_map(report, tmp_path)
    assert not np.any(np.all(info.canvas.plot == OCCUPIED_COLOUR, axis=2))
    assert info.obstacle_pixels.keys() == OBSTACLES.keys()


def test_heatmap_shows_gas_and_source(tmp_path: Path) -> None:
    report = synthetic_report(tmp_path)
    gmap = render_map(report, tmp_path)
    heat = render_heatmap(report, tmp_path)
    assert heat is not None
    img = cv2.imread(str(heat.image_path))
    plain = cv2.imread(str(gmap.image_path))
    source = report["gas"]["map"]["source"]
    assert math.hypot(source["x"] - LEAK[0], source["y"] - LEAK[1]) < 0.3
    assert heat.source_pixel == heat.canvas.world_to_pixel(source["x"], source["y"])
    assert _colour(img, heat.source_pixel) == SOURCE_COLOUR
    assert _colour(img, heat.ir_leak_pixel) == IR_COLOUR
    # Near the leak the free floor is coloured (TURBO red/orange), not white.
    near = (-1.05, 0.65)
    assert _colour(plain, gmap.canvas.world_to_pixel(*near)) == FREE_COLOUR
    b, g, r = _colour(img, heat.canvas.world_to_pixel(*near))
    assert r > 150 and b < 120, (b, g, r)
    # Far from every reading there is no data: the floor stays white.
    assert _colour(img, heat.canvas.world_to_pixel(4.5, -1.5)) == FREE_COLOUR


def test_no_heatmap_without_gas(tmp_path: Path) -> None:
    report = synthetic_report(tmp_path)
    del report["gas"]
    assert render_heatmap(report, tmp_path) is None
    write_html_report(tmp_path / "out", report)
    assert not (tmp_path / "out" / "heatmap.png").exists()
    assert (tmp_path / "out" / "map.png").exists()


def test_html_markers_photos_and_self_contained(run: tuple[dict[str, Any], Path]) -> None:
    _, page = run
    text = page.read_text()
    doc = parse_html(text)
    obstacles = doc.with_class("obstacle")
    assert sorted(e[1]["data-id"] for e in obstacles) == sorted(OBSTACLES)
    photos = doc.with_class("obstacle-photo")
    assert len(photos) == 2
    images = [attrs for tag, attrs in doc.elements if tag == "img"]
    assert len(images) == 4  # map, heatmap, two photos
    assert all(attrs["src"].startswith("data:image/png;base64,") for attrs in images)
    assert "http://" not in text and "https://" not in text
    assert not any(tag == "link" for tag, _ in doc.elements)
    assert [attrs.get("src") for tag, attrs in doc.elements if tag == "script"] == [None]
    assert INJECTED not in text and "&lt;script&gt;alert(&#34;x&#34;)" in text
    assert doc.with_class("status-failure")
    skipped = [a for _, a in doc.with_class("stat") if a.get("data-key") == "checkpoints_skipped"]
    assert len(skipped) == 1
    assert len(doc.with_class("skipped-checkpoint")) == 1
    assert len(doc.with_class("event")) == len(_events())
    assert "<details>" in text  # 24 events: collapsed
    # skill_failure + its skill_end count once, plus the mission's own reason.
    failures = [a for tag, a in doc.with_class("failure") if tag == "li"]
    assert len(failures) == 2
    assert len(doc.with_class("alarm")) >= 1


class _Text(HTMLParser):
    """The text of every element with a given class (entities decoded), and every tag."""

    def __init__(self) -> None:
        super().__init__()
        self.tags: list[str] = []
        self.texts: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append(tag)

    def handle_data(self, data: str) -> None:
        self.texts.append(data)


def test_hostile_text_is_escaped_everywhere(tmp_path: Path) -> None:
    """Mission names, log lines, operator answers, obstacle labels and every other string
    from report.json reach the page as text: no tag, attribute or script of theirs."""
    hostile = """<script>alert("x")</script><img src=x onerror='alert(1)'> & "q" 'a'"""
    report = synthetic_report(tmp_path)
    report.update(mission=hostile, reason=hostile, status=hostile)
    report["world"]["world"] = hostile
    report["obstacles"][0]["id"] = hostile
    report["obstacles"].append({"id": "x", "x": 1.0, "y": 1.0, "photo": hostile})
    report["logs"] = [{"t": 1.0, "level": hostile, "node": hostile, "message": hostile}]
    report["photos"] = [{"photo": hostile, "target": [1.0, 1.0], "t": 2.0, "node": hostile}]
    report["gas_readings"] = [
        {
            "t": 3.0,
            "node": hostile,
            "at": [1.0, 1.0],
            "mean": 1.0,
            "std": 0.1,
            "n": hostile,
            "threshold": 2.0,
            "unit": hostile,
        }
    ]
    report["alarms"].append({"detector": hostile, "outcome": hostile})
    report["checkpoints"]["skipped"].append({"point": [1.0, 1.0], "reason": hostile})
    report["handled"] = {hostile: 1}
    report["gas"]["map"]["source"]["method"] = hostile
    report["gas"]["detectors"].append({"id": hostile, "position": [0.0, 0.0], "level": 1.0})
    report["events"] += [
        {
            "t": 5.0,
            "type": "operator_question",
            "node": hostile,
            "detail": {"qid": "q1", "question": hostile, "options": [hostile]},
        },
        {
            "t": 6.0,
            "type": "operator_answer",
            "node": None,
            "detail": {"qid": "q1", "text": hostile},
        },
        {"t": 7.0, "type": hostile, "node": "n", "detail": {hostile: hostile}},
    ]
    text = write_html_report(tmp_path, report).read_text()
    assert "<script>alert" not in text and "<img src=x" not in text
    assert "onerror='" not in text and 'onerror="' not in text
    doc = _Text()
    doc.feed(text)
    # Only the page's own elements: one script, and images that are all data: URIs.
    assert doc.tags.count("script") == 1
    images = [a for tag, a in parse_html(text).elements if tag == "img"]
    assert images and all(a["src"].startswith("data:image/") for a in images)
    assert all(set(a) <= {"id", "class", "src", "width", "height", "alt"} for a in images)
    # ... and the hostile text, shown as the text it is, in each place it came from.
    shown = "".join(doc.texts)
    assert shown.count(hostile) >= 20, shown.count(hostile)
    ids = [a["data-id"] for _, a in parse_html(text).with_class("obstacle")]
    assert hostile in ids  # an attribute value, decoded back to the same string
    assert [a["class"] for _, a in parse_html(text).with_class("log")] == [
        "log script-alert-x-script-img-src-x-onerror-alert-1-q-a"
    ]


def test_photo_outside_directory_is_not_embedded(tmp_path: Path) -> None:
    report = synthetic_report(tmp_path / "run")
    _photo(tmp_path / "outside.png", (0, 0, 255))
    report["obstacles"][0]["photo"] = "../outside.png"
    report["obstacles"][1]["photo"] = "photos/missing.png"
    doc = parse_html(write_html_report(tmp_path / "run", report).read_text())
    assert not doc.with_class("obstacle-photo")
    assert len(doc.with_class("no-photo")) == 2


def test_malformed_report_still_renders(tmp_path: Path) -> None:
    report = {
        "mission": 5,
        "status": None,
        "path": [[0, "a", 1], "x", [1, 2, 3, 4]],
        "world": ["not", "a", "dict"],
        "obstacles": [{"id": "a"}, 3, {"x": 1, "y": "2"}, {"id": "b", "x": 1.0, "y": 1.0}],
        "checkpoints": {"skipped": [{"point": None}]},
        "events": [None, {"t": "z"}],
        "gas": {"map": {"heatmap": "../../etc/passwd"}},
        "alarms": "none",
    }
    page = write_html_report(tmp_path, report)
    doc = parse_html(page.read_text())
    assert len(doc.with_class("obstacle")) == 4
    info = render_map(report, tmp_path)
    assert list(info.obstacle_pixels) == ["b"]
    assert len(info.path_pixels) == 1


def test_report_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert report_command(tmp_path / "missing") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "missing" in err
    assert report_command(tmp_path) == 2
    assert "report.json" in capsys.readouterr().err
    (tmp_path / "report.json").write_text("{not json")
    assert report_command(tmp_path) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not valid JSON" in err
    synthetic = synthetic_report(tmp_path)
    (tmp_path / "report.json").write_text(json.dumps(synthetic))
    assert report_command(tmp_path) == 0
    assert capsys.readouterr().out.strip() == str(tmp_path / "report.html")
    assert {"report.html", "map.png", "heatmap.png"} <= {p.name for p in tmp_path.iterdir()}


def test_compiled_templates_are_cached_and_render_the_same(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Jinja2's bytecode cache spares each run compiling the templates (half the time
    # of writing report.html); the page must be the same with and without it.
    import jinja2

    from eva_missions.report import html

    assert isinstance(html.environment().bytecode_cache, jinja2.FileSystemBytecodeCache)
    _, cached = write_synthetic_run(tmp_path / "cached")
    html.environment.cache_clear()
    monkeypatch.setattr(html, "_bytecode_cache", lambda: None)
    try:
        assert html.environment().bytecode_cache is None
        _, fresh = write_synthetic_run(tmp_path / "fresh")
    finally:
        html.environment.cache_clear()
    strip = str(tmp_path)
    assert cached.read_text().replace(strip, "") == fresh.read_text().replace(strip, "")
