"""Bad input on the command line: one line naming the file or argument, exit 2, no traceback."""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT, eva, write_world

FLEET_FILES = ("missions/patrol.yaml", "missions/gas_alarm_response.yaml")
THREE_ENDPOINTS = ("tcp/127.0.0.1:9", "tcp/127.0.0.1:8", "tcp/127.0.0.1:7")


def _one_clean_line(stderr: str) -> str:
    lines = [line for line in stderr.strip().splitlines() if line]
    assert len(lines) == 1, stderr
    assert "Traceback" not in stderr
    return lines[0]


def test_yaml_syntax_error_names_file_line_and_column(tmp_path: Path) -> None:
    mission = tmp_path / "broken.yaml"
    mission.write_text("mission: x\nroot:\n  sequence: [\n")
    result = eva("run", str(mission), "--report", str(tmp_path / "r"))
    assert result.returncode == 2
    line = _one_clean_line(result.stderr)
    assert line.startswith(f"{mission}:")
    assert line.split(":")[1].isdigit() and line.split(":")[2].isdigit()


def test_unknown_node_is_reported_at_its_position(tmp_path: Path) -> None:
    mission = tmp_path / "unknown.yaml"
    mission.write_text("mission: x\nroot:\n  sequence:\n    - fly_to: {goal: [1, 2]}\n")
    result = eva("validate", str(mission))
    assert result.returncode == 2
    assert _one_clean_line(result.stderr).startswith(f"{mission}:4:7: unknown node 'fly_to'")


def test_validate_checks_triggers_as_eva_watch_reads_them(tmp_path: Path) -> None:
    """A trigger's typo is found before the mission is left to watch a platform."""
    mission = tmp_path / "alarm.yaml"
    mission.write_text(
        "mission: x\ntriggers:\n"
        "  - gas_alarm: {detectors: ['*'], treshold: 20.0}\n"
        "  - gas_alarm: {hold_s: .nan}\n"
        "  - fire_alarm: {}\n"
        "  - just text\n"
        "root: {wait: 1}\n"
    )
    result = eva("validate", str(mission))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.splitlines() == [
        f"{mission}:3:35: trigger: gas_alarm has no field 'treshold' "
        "(fields: detectors, hold_s, k, n, priority, threshold)",
        f"{mission}:4:25: trigger: gas_alarm.hold_s must be a number",
        f"{mission}:5:5: trigger: unknown trigger 'fire_alarm' (known: gas_alarm)",
        f"{mission}:6:5: trigger: each trigger must be a mapping with one key, e.g. gas_alarm",
    ]


def test_a_misspelt_top_level_key_and_a_big_integer_read_as_written(tmp_path: Path) -> None:
    mission = tmp_path / "typo.yaml"
    mission.write_text(
        "mission: x\nparamz: {}\nroot:\n  retry: {times: 100000000, do: {succeed: {}}}\n"
    )
    result = eva("validate", str(mission))
    assert result.returncode == 2
    first, second = result.stderr.splitlines()
    assert first.startswith(
        f"{mission}:2:1: unknown key 'paramz' in mission file (did you mean 'params'?"
    )
    assert second.endswith("'retry': 'times' must be <= 1000000, got 100000000")


def test_lockdown_of_every_robot_takes_no_robot() -> None:
    result = eva("lockdown", "--all", "--robot", "eva", "--connect", "tcp/127.0.0.1:9")
    assert result.returncode == 2
    assert (
        _one_clean_line(result.stderr) == "eva lockdown: --all is every robot: it takes no --robot"
    )


def test_all_errors_are_reported_together(tmp_path: Path) -> None:
    mission = tmp_path / "two.yaml"
    mission.write_text(
        "mission: x\nroot:\n  sequence:\n"
        "    - navigate: {goal: [1, 2], speed: 3}\n    - navigate: {}\n"
    )
    result = eva("validate", str(mission))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert any(":4:" in line and "no argument 'speed'" in line for line in lines)
    assert any(":5:" in line and "needs argument 'goal'" in line for line in lines)


@pytest.mark.parametrize(
    "body, message",
    [
        ("map: map.yaml\nweather: rain\n", "unknown key 'weather'"),
        ("map: map.yaml\nrobot: {start: [0, zero, 0]}\n", "robot.start must be a number"),
        ("map: nowhere.yaml\n", "cannot read map file"),
        (
            "map: map.yaml\nobstacles:\n  - {shape: box, center: [40, 40], size: [0.3, 0.3]}\n",
            "outside the map",
        ),
        ("map: map.yaml\nlidar: ultra\n", "lidar 'ultra' is not one of"),
        ("map: map.yaml\nrobot: {start: [-1.525, 0.875, 0]}\n", "not in free space"),
        (
            "map: map.yaml\nobstacles:\n  - {shape: cylinder, center: [0.05, 0.0], radius: 0.2}\n",
            "robot.start (0, 0) is inside obstacles[0]",
        ),
        (
            "map: map.yaml\ngas_detectors:\n"
            "  - {id: gd-1, position: [0.1, 0.8], fault: {type: melt, at: 1.0}}\n",
            "gas_detectors[0].fault",
        ),
        (
            "map: map.yaml\ngas_detectors:\n"
            "  - {id: gd-1, position: [0.1, 0.8], fault: {type: spike, at: -3.0}}\n",
            "gas_detectors[0].fault",
        ),
        ("map: map.yaml\nlidar: {noise_std: -1}\n", "lidar:"),
        ("map: map.yaml\nlidar: {beams: 360, sparkle: 1}\n", "lidar:"),
    ],
)
def test_bad_world_files_exit_2_with_one_line(tmp_path: Path, body: str, message: str) -> None:
    world = write_world(tmp_path / "w", body)
    result = eva(
        "run", "missions/goto.yaml", "--world", str(world), "--report", str(tmp_path / "r")
    )
    assert result.returncode == 2
    line = _one_clean_line(result.stderr)
    assert str(world) in line and message in line


@pytest.mark.parametrize(
    "args, message",
    [
        (["--param", "goal"], "expected NAME=VALUE"),
        (["--param", "nothing=1"], "no parameter 'nothing'"),
        (["--speed", "fast"], "--speed"),
        (["--connect", "localhost"], "--connect"),
        (["--tick", "0"], "--tick"),
        (["--tick", "nan"], "--tick"),
        (["--tick", "1e-9"], "--tick must be from 0.01 to 1 sim seconds, got 1e-09"),
        (["--report", ""], "--report: expected a folder, got ''"),
        (["--control", ""], "--control: endpoint ''"),
        (["--connect", ""], "--connect: endpoint ''"),
        (["--max-time", "-1"], "--max-time"),
        (["--max-time", "nan"], "--max-time"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(tmp_path: Path, args: list[str], message: str) -> None:
    result = eva("run", "missions/goto.yaml", "--report", str(tmp_path), *args)
    assert result.returncode == 2
    assert message in _one_clean_line(result.stderr)
    assert not (tmp_path / "report.json").exists()  # refused before anything ran


@pytest.mark.parametrize(
    "args, message",
    [
        (["run", "missions/goto.yaml", "--seed", "-1"], "--seed"),
        (["run", "missions/goto.yaml", "--robot", "a/b"], "robot name 'a/b'"),
        (["run", "missions/goto.yaml", "--control", "tcp/0.0.0.0:7000"], "--control"),
        (["watch", "missions/gas_alarm_response.yaml", "--control", "tcp/10.0.0.5:7000"], "tls/"),
        (
            ["watch", "missions/patrol.yaml", "missions/gas_alarm_response.yaml", "--param", "x=1"],
            "--param x: none of the missions has a parameter 'x'",
        ),
        (
            [
                "watch",
                "missions/patrol.yaml",
                "missions/gas_alarm_response.yaml",
                "--idle-tick",
                "1",
            ],
            "--idle-tick goes with --schedule",
        ),
        (
            [
                "watch",
                "missions/patrol.yaml",
                "missions/gas_alarm_response.yaml",
                "--state",
                "s.json",
            ],
            "--state goes with --schedule",
        ),
        (
            ["watch", "missions/patrol.yaml", "missions/gas_alarm_response.yaml", "--robots", "a,"],
            "--robots a,: robot name ''",
        ),
        (
            ["watch", *FLEET_FILES, "--robots", "a,b", "--connect", ",".join(THREE_ENDPOINTS)],
            "--connect: 3 endpoints for 2 robots",
        ),
        (
            ["watch", *FLEET_FILES, "--robots", "a,b", "--robot", "a"],
            "--robot does not go with --robots",
        ),
        # a response mission's parameter is checked at the start, not when an alarm comes
        # (the alarm was dropped then, and the watch still ended SUCCESS)
        (["watch", *FLEET_FILES, "--param", "standoff=-5"], "'standoff' must be >= 0.2 m"),
        (
            [
                "watch",
                *FLEET_FILES,
                "--world",
                "worlds/vg12_fleet/world.yaml",
                "--robots",
                "alpha,bravo",
                "--param",
                "bravo:samples=1000",
            ],
            "eva watch: robot bravo: missions/gas_alarm_response.yaml:1:1: --param samples",
        ),
        (
            [
                "watch",
                "missions/gas_alarm_response.yaml",
                "--schedule",
                "schedules/vg12_day.yaml",
                "--state",
                "{tmp}/nowhere/state.json",
            ],
            "the folder {tmp}/nowhere does not exist",
        ),
        (["sim", "--seed", "-1"], "--seed"),
        (["sim", "--listen", ""], "--listen: endpoint ''"),
        (["sim", "--listen", "tcp/127.0.0.1:9", "--connect", "tcp/127.0.0.1:9"], "together"),
        (["sim", "--truth", "{tmp}"], "is a folder"),
        (["sim", "--truth", "{tmp}/afile/truth.json"], "is a file, not a folder"),
        (["ros1-sim", "--seed", "-2"], "--seed"),
        (["ros1-bridge", "--listen", "tcp/0.0.0.0:7449"], "reachable from other machines"),
        (["status", "--connect", "tcp/127.0.0.1:9", "--timeout", "nan"], "--timeout"),
        (["status", "--connect", "tcp/127.0.0.1:9", "--timeout", "-1"], "--timeout"),
    ],
)
def test_bad_values_that_python_would_take_exit_2(
    tmp_path: Path, args: list[str], message: str
) -> None:
    """Values ``int`` and ``float`` accept but no run can use: refused before anything
    starts (a negative seed had crashed the simulator and left ``eva run`` waiting for
    it; a truth path that is a folder lost the ground truth at exit; a control endpoint
    other machines reach took pause, cancel and goto from anyone)."""
    (tmp_path / "afile").write_text("in the way of a folder")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in args]
    result = eva(*argv, "--report", str(tmp_path)) if args[0] in ("run", "watch") else eva(*argv)
    assert result.returncode == 2, result.stderr
    assert message.replace("{tmp}", str(tmp_path)) in _one_clean_line(result.stderr)


@pytest.mark.parametrize("value", ["0", "-5", "inf", "nan", "soon"])
def test_a_duration_that_is_not_a_positive_number_is_refused(tmp_path: Path, value: str) -> None:
    result = eva(
        "watch", "missions/gas_alarm_response.yaml", "--duration", value, "--report", str(tmp_path)
    )
    assert result.returncode == 2
    assert "--duration" in _one_clean_line(result.stderr)
    assert not (tmp_path / "watch.json").exists()


def test_missing_mission_file(tmp_path: Path) -> None:
    result = eva("run", str(tmp_path / "nope.yaml"))
    assert result.returncode == 2
    assert "nope.yaml" in _one_clean_line(result.stderr)


def test_connect_to_nothing_is_a_clear_error_not_a_hang(tmp_path: Path) -> None:
    from eva_missions.transport.session import free_loopback_endpoint

    result = eva(
        "run",
        "missions/goto.yaml",
        "--connect",
        free_loopback_endpoint(),
        "--report",
        str(tmp_path),
        timeout=60,
    )
    assert result.returncode == 2
    assert "no backend" in _one_clean_line(result.stderr)


def _simulators_of(report: Path) -> list[str]:
    """Live embedded simulators whose truth file would go to ``report``."""
    import subprocess

    found = subprocess.run(
        ["pgrep", "-f", f"sim_backend.*{report}"], capture_output=True, text=True, timeout=10
    )
    return found.stdout.split()


@pytest.mark.parametrize(
    ("mission_text", "extra"),
    [
        ("mission: x\nroot:\n  sequence: [\n", ()),  # found by the compiler
        ("mission: x\nroot:\n  wait: {seconds: 1}\n", ("--param", "1bad=2")),  # by cli
        ("mission: x\nroot:\n  wait: {seconds: 1}\n", ("--tick", "5")),  # by run_command
    ],
)
def test_bad_input_kills_the_simulator_started_for_it(
    tmp_path: Path, mission_text: str, extra: tuple[str, ...]
) -> None:
    # `eva run` starts its embedded simulator first (it loads on the other core); input
    # found bad afterwards must leave neither the child nor a truth file behind.
    mission = tmp_path / "m.yaml"
    mission.write_text(mission_text)
    report = tmp_path / "report"
    result = eva("run", str(mission), "--report", str(report), *extra)
    assert result.returncode == 2, result.stderr
    _one_clean_line(result.stderr)
    assert not (report / "sim_truth.json").exists()
    assert _simulators_of(report) == []


@pytest.mark.parametrize("args", [("schema",), ("validate", "missions/goto.yaml")])
def test_output_to_a_full_disk_is_one_line_and_exit_1(args: tuple[str, ...]) -> None:
    with open("/dev/full", "w") as full:
        result = subprocess.run(
            [sys.executable, "-m", "eva_missions.cli", *args],
            cwd=ROOT,
            stdout=full,
            stderr=subprocess.PIPE,
            text=True,
            timeout=60,
        )
    assert result.returncode == 1
    assert _one_clean_line(result.stderr) == "eva: cannot write the output: No space left on device"


def test_a_listen_port_in_use_is_one_line_without_source_paths() -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        endpoint = f"tcp/127.0.0.1:{taken.getsockname()[1]}"
        result = eva("sim", "--listen", endpoint)
    assert result.returncode == 2
    line = _one_clean_line(result.stderr)
    assert line.startswith(f"eva sim: cannot listen on {endpoint}: ") and "in use" in line
    assert ".rs:" not in line
