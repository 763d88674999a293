"""World files: bounded reads, non-text files, reflectivity, material and odometry keys."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import eva, write_world

from sim_backend.odometry import Odometry
from sim_backend.world import MAX_FILE_BYTES, WorldError, load_world


def _one_line(stderr: str) -> str:
    lines = [line for line in stderr.strip().splitlines() if line]
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    return lines[0]


def test_binary_world_file_is_not_a_text_file(tmp_path: Path) -> None:
    world = tmp_path / "world.yaml"
    world.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00\x01binary")
    result = eva("run", "missions/goto.yaml", "--world", str(world), "--report", str(tmp_path))
    assert result.returncode == 2
    assert _one_line(result.stderr).endswith(f"{world}: not a text file")


def test_world_and_map_on_dev_zero_are_refused_at_once(tmp_path: Path) -> None:
    result = eva(
        "run", "missions/goto.yaml", "--world", "/dev/zero", "--report", str(tmp_path), timeout=30
    )
    assert result.returncode == 2
    assert "/dev/zero: cannot read world file (not a regular file)" in _one_line(result.stderr)
    world = write_world(tmp_path / "w", "map: /dev/zero\n")
    result = eva(
        "run", "missions/goto.yaml", "--world", str(world), "--report", str(tmp_path), timeout=30
    )
    assert result.returncode == 2
    line = _one_line(result.stderr)
    assert str(world) in line and "/dev/zero: cannot read map file (not a regular file)" in line


def test_oversized_and_nul_files_are_refused(tmp_path: Path) -> None:
    big = tmp_path / "big.yaml"
    big.write_bytes(b"#" * (MAX_FILE_BYTES + 1))
    with pytest.raises(WorldError, match="larger than 4 MiB"):
        load_world(big)
    nul = tmp_path / "nul.yaml"
    nul.write_bytes(b"map: map.yaml\n\x00\n")
    with pytest.raises(WorldError, match="nul.yaml: not a text file"):
        load_world(nul)


def test_reflectivity_material_and_wall_reflectivity(tmp_path: Path) -> None:
    world = load_world(
        write_world(
            tmp_path / "ok",
            (
                "map: map.yaml\nwall_reflectivity: 0.6\nobstacles:\n"
                "  - {shape: box, center: [2.0, -1.7], size: [0.3, 0.4], reflectivity: 0.05}\n"
                "  - {shape: cylinder, center: [4.5, 0.1], radius: 0.1, material: shiny}\n"
            ),
        )
    )
    assert world.wall_reflectivity == 0.6
    assert [(o.reflectivity, o.material) for o in world.obstacles] == [
        (0.05, "matte"),
        (0.5, "shiny"),
    ]
    for body, message in [
        (
            "obstacles:\n  - {shape: box, center: [2, -1.7], size: [0.3, 0.4], reflectivity: 2}\n",
            "obstacles[0].reflectivity must be between 0 and 1",
        ),
        (
            "obstacles:\n  - {shape: box, center: [2, -1.7], size: [0.3, 0.4], material: chrome}\n",
            "obstacles[0].material must be one of: matte, shiny",
        ),
        ("wall_reflectivity: dark\n", "wall_reflectivity must be a number"),
        ("lidar: ultra\n", "lidar 'ultra' is not one of: standard, ideal, high"),
        ("odometry: {track_error: 0.7}\n", "odometry: odometry track_error must be in"),
        ("odometry: {wheel_radius_error: [0.01]}\n", "wheel_radius_error must be [left, right]"),
        ("odometry: {preset: perfect}\n", "odometry preset must be 'standard' or 'ideal'"),
        ("odometry: {wheels: 3}\n", "'odometry' must be a mapping with keys among"),
    ]:
        with pytest.raises(WorldError, match=message.replace("[", r"\[").replace("]", r"\]")):
            load_world(write_world(tmp_path / "bad", "map: map.yaml\n" + body))


def test_standard_odometry_draws_a_unit_ideal_has_none() -> None:
    a = Odometry.from_spec((0, 0, 0), {}, 1)
    b = Odometry.from_spec((0, 0, 0), {}, 2)
    assert a.wheel_radius_error != b.wheel_radius_error and a.turn_slip > 0
    ideal = Odometry.from_spec((0, 0, 0), {"preset": "ideal", "alphas": [0, 0, 0, 0]}, 1)
    assert ideal.wheel_radius_error == (0.0, 0.0) and ideal.track_error == 0.0
    assert ideal.turn_slip == 0.0 and ideal.alphas == (0.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"resolution": ".nan"}, "resolution must be > 0"),
        ({"resolution": ".inf"}, "resolution must be > 0"),
        ({"origin": "[.nan, -10, 0]"}, "origin must be finite"),
        ({"occupied_thresh": "0.1", "free_thresh": "0.9"}, "free_thresh < occupied_thresh"),
        ({"occupied_thresh": "1.5"}, "occupied_thresh <= 1"),
    ],
)
def test_map_file_values_that_parse_but_mean_nothing(
    tmp_path: Path, changes: dict[str, str], message: str
) -> None:
    """A nan resolution had been taken and surfaced as 'robot.start not in free space'."""
    import shutil

    from eva_missions.gridmap import GridMap, MapError

    source = Path(__file__).resolve().parents[1] / "worlds" / "vg12"
    shutil.copy(source / "map.pgm", tmp_path / "map.pgm")
    lines = []
    for line in (source / "map.yaml").read_text().splitlines():
        key = line.split(":", 1)[0]
        lines.append(f"{key}: {changes[key]}" if key in changes else line)
    (tmp_path / "map.yaml").write_text("\n".join(lines) + "\n")
    with pytest.raises(MapError, match=message):
        GridMap.load(tmp_path / "map.yaml")


VG12_START = "map: map.yaml\nrobot: {start: [2.0, 0.35, 0.0]}\n"


@pytest.mark.parametrize(
    "body, message",
    [
        # where the robot cannot stand: the load says so, not a navigate's bare "unreachable"
        ("map: map.yaml\nrobot: {start: [2.0, -0.15, 0.0]}\n", "robot.start (2, -0.15) is 0.0"),
        (VG12_START + "dock: [-1.525, 0.875, 0.0]\n", "dock (-1.525, 0.875) is not in free"),
        (VG12_START + "dock: [50.0, 50.0, 0.0]\n", "dock (50, 50) is not in free space"),
        (VG12_START + "dock: [2.0, -0.15, 0.0]\n", "m from a wall: the robot (inscribed radius"),
        (
            VG12_START + "dock: [1.0, -2.3, 0.0]\n"
            "obstacles: [{shape: cylinder, center: [1.0, -2.3], radius: 0.2}]\n",
            "dock (1, -2.3) is inside obstacles[0]",
        ),
        (
            VG12_START + "gas_leaks: [{center: [60.0, 1.5], spread: 2.0}]\n",
            "gas_leaks[0].center (60, 1.5) is outside the map (x ",
        ),
        (
            VG12_START + "obstacles: [{shape: box, center: [60.0, 1.5], size: [1, 1]}]\n",
            "obstacles[0] at (60, 1.5) is outside the map (x ",
        ),
        # keys that were taken and then ignored
        (VG12_START + "ir_plume_radius: 0.5\n", "unknown key 'ir_plume_radius'"),
        (
            VG12_START + "gas_detectors: [{id: gd-1, position: [0.15, 0.84], noise: 2}]\n",
            "gas_detectors[0] must be a mapping with id, position and optional fault",
        ),
        (
            VG12_START + "obstacles: [{shape: box, center: [3, 1], size: [.2, .2], radius: 1}]\n",
            "obstacles[0]: a box has no 'radius'",
        ),
        (
            VG12_START + "obstacles: [{shape: cylinder, center: [3, 1], radius: .1, yaw: 1}]\n",
            "obstacles[0]: a cylinder has no 'yaw'",
        ),
        (
            VG12_START + "obstacles: [{shape: cylinder, center: [3, 1], radius: .1, name: 7}]\n",
            "obstacles[0].name must be a non-empty string",
        ),
        (
            VG12_START + "obstacles: [{shape: cylinder, center: [3, 1], radius: .1, name: a},\n"
            "  {shape: cylinder, center: [4, 1], radius: .1, name: a}]\n",
            "obstacles: the name 'a' is given twice",
        ),
        (
            VG12_START
            + "obstacles: [{shape: cylinder, center: [3, 1], radius: .1, color: [true, 0, 0]}]\n",
            "obstacles[0].color must be [r, g, b] with integers 0..255",
        ),
        # the mission files' loader: the line, and what is wrong there
        (VG12_START + "dock: [0, 0, 0]\ndock: [1, 1, 0]\n", "duplicate key 'dock'"),
        (VG12_START + "obstacles:\n\t- {shape: box}\n", "tab character in indentation"),
        ("", "empty world file"),
    ],
)
def test_world_mistakes_are_named_at_load(tmp_path: Path, body: str, message: str) -> None:
    world = write_world(tmp_path / "w", body)
    with pytest.raises(WorldError) as info:
        load_world(world)
    text = str(info.value)
    assert message in text and str(world) in text and "\n" not in text, text


def test_a_map_image_is_bounded_before_it_is_decoded(tmp_path: Path) -> None:
    # 30000 x 30000 cells in a header of a few bytes: the decode alone took 7 GB
    world = write_world(tmp_path / "w", VG12_START)
    (tmp_path / "w" / "map.pgm").write_bytes(b"P5\n30000 30000\n255\n" + bytes(1000))
    result = eva("validate", "--world", str(world), "missions/goto.yaml", timeout=30)
    assert result.returncode == 2
    line = _one_line(result.stderr)
    assert "map image 'map.pgm' is 30000 x 30000 cells; at most 4194304" in line
    (tmp_path / "w" / "map.tif").write_bytes(b"II*\x00" + bytes(100))
    yaml_text = (tmp_path / "w" / "map.yaml").read_text().replace("map.pgm", "map.tif")
    (tmp_path / "w" / "map.yaml").write_text(yaml_text)
    with pytest.raises(WorldError, match="'map.tif' is not a PGM, PNG, BMP or JPEG image"):
        load_world(world)
    (tmp_path / "w" / "map.yaml").write_text(
        yaml_text.replace("map.tif", "map.pgm") + "mode: scale\n"
    )
    with pytest.raises(WorldError, match="mode 'scale' is not supported"):
        load_world(world)


def test_map_image_sizes_come_from_their_headers(tmp_path: Path) -> None:
    import cv2
    import numpy as np

    from eva_missions.gridmap import image_size

    image = np.zeros((37, 53), np.uint8)
    for ext in ("png", "pgm", "bmp", "jpg"):
        cv2.imwrite(str(tmp_path / f"map.{ext}"), image)
        assert image_size(tmp_path / f"map.{ext}") == (53, 37), ext
    # a JPEG whose metadata (two APP1 segments of 65000 bytes) puts the frame header past
    # the first 64 KiB is still read
    jpeg = (tmp_path / "map.jpg").read_bytes()
    app1 = b"\xff\xe1" + (65002).to_bytes(2, "big") + bytes(65000)
    (tmp_path / "big.jpg").write_bytes(jpeg[:2] + app1 + app1 + jpeg[2:])
    assert image_size(tmp_path / "big.jpg") == (53, 37)
    (tmp_path / "map.pgm").write_bytes(b"P5\n# a comment\n53 37\n255\n" + bytes(53 * 37))
    assert image_size(tmp_path / "map.pgm") == (53, 37)
    (tmp_path / "junk.png").write_bytes(b"\x89PNG\r\n\x1a\n")
    assert image_size(tmp_path / "junk.png") is None
