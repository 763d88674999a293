"""The ROS 1 commands' inputs: config files, a missing master, finding rospy, and a
robot that lacks a topic (``unsupported``, never a hang)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from ros1_harness import ROOT, Ros1Backend, eva_command, free_port, ros_env

from eva_ros1.config import DEFAULTS, ConfigError, load_config


def _bridge(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return eva_command(
        "ros1-bridge", "--listen", f"tcp/127.0.0.1:{free_port()}", *args, env=env, timeout=30
    )


def test_config_overrides_the_turtlebot3_defaults(tmp_path: Path) -> None:
    path = tmp_path / "robot.yaml"
    path.write_text(
        "scan_topic: /base_scan\ncamera_type: compressed\nbattery_topic: null\n"
        "dock: [1, 2]\nmap_timeout_s: 3\n"
    )
    config = load_config(path)
    assert config.scan_topic == "/base_scan" and config.camera_type == "compressed"
    assert config.battery_topic == "" and config.dock == (1.0, 2.0, 0.0)
    assert config.map_timeout_s == 3.0 and config.cmd_vel_topic == DEFAULTS.cmd_vel_topic
    assert DEFAULTS.move_base_action == "move_base" and DEFAULTS.base_frame == "base_footprint"


@pytest.mark.parametrize(
    ("text", "line", "words"),
    [
        ("scan_topic: /scan\n\nscan_topik: /x\n", 3, "unknown key 'scan_topik'"),
        ("map_timeout_s: 5\nmap_timeout_s: 6\n", 2, "given twice"),
        ("camera_type: png\n", 1, "one of image, compressed"),
        ("scan_topic: [1]\n", 1, "must be a string"),
        ("map_timeout_s: -1\n", 1, "(0, 3600]"),
        ("dock: [1]\n", 1, "'dock' must be"),
        ("a: [1,\n", 2, "not valid YAML"),
        ("- scan_topic\n", 1, "must be a mapping"),
        ("cmd_vel_topic: ''\n", 1, "must not be empty"),
    ],
)
def test_bad_config_is_one_line_with_file_and_line(tmp_path: Path, text, line, words) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    message = str(info.value)
    assert message.startswith(f"{path}:{line}: ") and words in message, message
    result = _bridge("--config", str(path))
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [f"eva ros1-bridge: {message}"]


def test_missing_config_file_and_bad_arguments(tmp_path: Path) -> None:
    result = _bridge("--config", str(tmp_path / "nope.yaml"))
    assert result.returncode == 2 and "nope.yaml:1: cannot read" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    result = eva_command("ros1-bridge", "--listen", "nowhere", timeout=30)
    assert result.returncode == 2 and "endpoint 'nowhere'" in result.stderr
    result = eva_command("ros1-sim", "--world", str(tmp_path / "none.yaml"), timeout=30)
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1


def test_no_ros_master_is_one_line_and_exit_2(tmp_path: Path) -> None:
    env = ros_env(free_port(), tmp_path)  # nothing listens there
    commands = ("ros1-bridge", "ros1-sim")
    started = time.monotonic()
    children = [
        subprocess.Popen([sys.executable, "-m", "eva_missions.cli", command], cwd=ROOT, env=env,
                         stderr=subprocess.PIPE, text=True)
        for command in commands
    ]  # fmt: skip
    for command, child in zip(commands, children, strict=True):
        _, stderr = child.communicate(timeout=30)
        assert child.returncode == 2
        assert stderr.strip().splitlines() == [
            f"eva {command}: no ROS master answers at ROS_MASTER_URI="
            f"{env['ROS_MASTER_URI']} (start roscore)"
        ]
    assert time.monotonic() - started < 15


FIND_ROSPY = (
    "import sys; from eva_ros1.rosenv import ensure_ros; ensure_ros(); "
    "import rospy, actionlib, tf2_ros, numpy; "
    "print(rospy.__file__); print(numpy.__file__); print(sys.version.split()[0])"
)


def _python(python: str, code: str, **env: str) -> subprocess.CompletedProcess[str]:
    clean = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run(
        [python, "-c", code],
        cwd=ROOT,
        env={**clean, **env},
        capture_output=True,
        text=True,
        timeout=60,
    )


def test_rospy_from_the_project_venv_with_and_without_pythonpath() -> None:
    for env in ({}, {"PYTHONPATH": "/usr/lib/python3/dist-packages"}):
        result = _python(sys.executable, FIND_ROSPY, **env)
        assert result.returncode == 0, result.stderr
        rospy_file, numpy_file, _ = result.stdout.splitlines()
        assert rospy_file.startswith("/usr/lib/python3/dist-packages/rospy/")
        if not env:  # appended at the end: the venv's own numpy still wins
            assert "/usr/lib/python3/dist-packages" not in numpy_file


def test_rospy_from_a_system_site_packages_venv(tmp_path: Path) -> None:
    base = getattr(sys, "_base_executable", sys.executable)
    venv = tmp_path / "venv"
    subprocess.run(
        [base, "-m", "venv", "--system-site-packages", "--without-pip", str(venv)],
        check=True,
        timeout=60,
    )
    code = f"import sys; sys.path.insert(0, {str(ROOT)!r}); " + FIND_ROSPY.replace(
        ", numpy", ""
    ).replace("print(numpy.__file__); ", "")
    result = _python(str(venv / "bin" / "python"), code)
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines()[0].startswith("/usr/lib/python3/dist-packages/rospy/")


def test_missing_rospy_says_what_to_install() -> None:
    code = (
        "import sys; sys.path = [p for p in sys.path if 'dist-packages' not in p]; "
        "import eva_ros1.rosenv as r; r.DIST_PACKAGES = '/nonexistent'; "
        "r.require_ros('eva ros1-bridge')"
    )
    result = _python(sys.executable, code)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1
    assert "'rospy' not found" in lines[0]
    assert "apt-get install ros-core python3-rospy python3-actionlib" in lines[0]


def test_a_topic_that_never_appears_is_unsupported_never_a_hang(tmp_path: Path) -> None:
    from eva_missions import protocol
    from eva_missions.protocol import Keys
    from eva_missions.transport.errors import RemoteError
    from eva_missions.transport.liveliness import LivelinessWatch
    from eva_missions.transport.rpc import RpcClient
    from eva_missions.transport.session import open_session

    config = tmp_path / "robot.yaml"
    config.write_text("camera_topic: /no/camera\ngas_topic: /no/gas\nir_topic: /no/ir\n")
    backend = Ros1Backend(tmp_path / "ros1", bridge_args=("--config", str(config)))
    try:
        keys = Keys(protocol.DEFAULT_ROBOT)
        with open_session(connect=[backend.endpoint]) as session:
            alive = LivelinessWatch(session, keys.alive)
            assert alive.wait_alive(30)
            rpc = RpcClient(session, timeout_s=5.0)
            info = rpc.call(keys.service("world_info"))
            caps = set(info["capabilities"])
            assert {"navigate", "scan", "battery", "circle", "rotate"} <= caps
            assert not caps & {"gas", "camera/rgb", "camera/ir"}
            for kind, topic in (("rgb", "/no/camera"), ("ir", "/no/ir")):
                started = time.monotonic()
                with pytest.raises(RemoteError) as error:
                    rpc.call(keys.service(f"camera/{kind}"))
                assert time.monotonic() - started < 2.0
                assert "unsupported" in str(error.value) and topic in str(error.value)
            assert rpc.call(keys.service("state"))["gas"] is None
            alive.close()
    finally:
        backend.stop()


def test_a_second_robot_s_bridge_gets_a_node_name_of_its_own(tmp_path: Path) -> None:
    # ROS evicts a node whose name another takes: two robots' bridges on one master with
    # the one default name shut the first down, and its mission
    from dataclasses import replace

    from eva_ros1.bridge import with_node_name

    assert with_node_name(DEFAULTS, "eva").node_name == "eva_bridge"
    assert with_node_name(DEFAULTS, "x3").node_name == "eva_bridge_x3"
    named = replace(DEFAULTS, node_name="my_bridge")  # a config that names it: kept
    assert with_node_name(named, "x3").node_name == "my_bridge"
