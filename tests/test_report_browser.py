"""report.html in a real browser: headless Chromium renders it, loads every picture, and
the screenshot is a real picture (not blank).

Chromium is required, not optional: CI installs it (``apt-get install -y chromium``).
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest
from test_report_render import OBSTACLES, parse_html, write_synthetic_run

BROWSER_TIMEOUT_S = 30
WINDOW = (1400, 3000)


def _chromium() -> str:
    path = shutil.which("chromium")
    if path is None:
        pytest.fail(
            "chromium is not installed: the report browser test needs it "
            "(apt-get install -y chromium)"
        )
    return path


def _browse(page: Path, profile: Path, *mode: str) -> subprocess.CompletedProcess[str]:
    """Headless Chromium on the page with every network path shut (the page is local)."""
    args = [
        _chromium(),
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--host-resolver-rules=MAP * ~NOTFOUND",
        f"--user-data-dir={profile}",
        f"--window-size={WINDOW[0]},{WINDOW[1]}",
        *mode,
        page.resolve().as_uri(),
    ]
    return subprocess.run(
        args, capture_output=True, text=True, timeout=BROWSER_TIMEOUT_S, check=False
    )


@pytest.fixture(scope="module")
def page(tmp_path_factory: pytest.TempPathFactory) -> Path:
    _, html_path = write_synthetic_run(tmp_path_factory.mktemp("browser-report"))
    return html_path


def test_dom_has_markers_and_loaded_photos(page: Path, tmp_path: Path) -> None:
    result = _browse(page, tmp_path / "profile", "--dump-dom")
    assert result.returncode == 0, result.stderr[-2000:]
    doc = parse_html(result.stdout)
    # The page's own script ran after load (and set data-ready on <body>).
    assert any(tag == "body" and attrs.get("data-ready") == "yes" for tag, attrs in doc.elements)
    assert sorted(a["data-id"] for _, a in doc.with_class("obstacle")) == sorted(OBSTACLES)
    photos = doc.with_class("obstacle-photo")
    assert len(photos) == 2
    assert all(attrs.get("data-loaded") == "yes" for _, attrs in photos), photos
    images = [attrs for tag, attrs in doc.elements if tag == "img"]
    assert {attrs.get("id") for attrs in images} >= {"map-image", "heatmap-image"}
    assert all(attrs.get("data-loaded") == "yes" for attrs in images)


def test_screenshot_is_a_real_picture(page: Path, tmp_path: Path) -> None:
    shot = tmp_path / "report.png"
    result = _browse(page, tmp_path / "profile", f"--screenshot={shot}")
    assert result.returncode == 0, result.stderr[-2000:]
    assert shot.is_file(), result.stderr[-2000:]
    assert shot.read_bytes().startswith(b"\x89PNG\r\n\x1a\n")
    img = cv2.imread(str(shot))
    assert img is not None and img.shape[:2] == (WINDOW[1], WINDOW[0])
    packed = img.reshape(-1, 3).astype(np.int64) @ np.array([1, 256, 65536])
    n_colours = len(np.unique(packed))
    assert n_colours > 100, n_colours  # text, map and heatmap: far from one colour
    # The red FAILURE badge is drawn near the top of the page.
    top = img[:150].astype(int)
    red = (top[..., 2] > 180) & (top[..., 1] < 80) & (top[..., 0] < 80)
    assert red.sum() > 200, red.sum()
