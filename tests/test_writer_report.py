"""Issue 19 (4): the report shows what was inspected: every photo (point targets too) in
report.json and the HTML, gas readings on the map and in the HTML (with their unit),
warn and error logs in the summary."""

from __future__ import annotations

from pathlib import Path

import cv2

from eva_missions.report.canvas import GAS_BELOW_COLOUR, PHOTO_COLOUR
from eva_missions.report.map_image import render_map
from tests.conftest import eva, read_json

MISSION = """mission: rep
root:
  sequence:
    - photograph: {target: [1.5, -1.0], radius: 1.0}
    - gas_check: {samples: 3}
    - log: {message: "pressure gauge unreadable", level: warn}
    - log: {message: "valve <leaking>", level: error}
    - log: "all done"
"""


def test_report_shows_photos_gas_and_logs(tmp_path: Path) -> None:
    mission = tmp_path / "rep.yaml"
    mission.write_text(MISSION)
    out = tmp_path / "r"
    result = eva("run", str(mission), "--report", str(out), "--speed", "max")
    assert result.returncode == 0, result.stderr
    report = read_json(out / "report.json")
    (photo,) = report["photos"]
    assert photo["target"] == [1.5, -1.0] and (out / photo["photo"]).is_file()
    (gas,) = report["gas_readings"]
    assert gas["unit"] == "%LEL" and gas["n"] == 3 and len(gas["at"]) == 2
    assert [(x["level"], x["message"]) for x in report["logs"]] == [
        ("warn", "pressure gauge unreadable"),
        ("error", "valve <leaking>"),
    ]
    html = (out / "report.html").read_text()
    assert '<section id="photos"><h2>Photos (1)</h2>' in html
    assert 'class="target-photo" src="data:image/png;base64,' in html
    assert '<section id="logs"><h2>Warnings and errors (2)</h2>' in html
    assert "valve &lt;leaking&gt;" in html and "all done</li>" not in html
    assert '<section id="gas-readings">' in html and "%LEL" in html
    assert 'data-key="logs"' in html  # a card in the summary
    info = render_map(report, out)
    image = cv2.imread(str(info.image_path))
    (photo_px,) = info.photo_pixels
    (gas_px,) = info.gas_pixels
    assert tuple(int(v) for v in image[photo_px[1], photo_px[0] + 5]) == PHOTO_COLOUR
    assert tuple(int(v) for v in image[gas_px[1], gas_px[0]]) == GAS_BELOW_COLOUR
