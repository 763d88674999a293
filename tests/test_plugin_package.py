"""Plugins: a skill and a node from a separately installed package work with no change to
Eva (examples/eva-lighting-plugin installed into a fresh virtual environment), and a
broken or clashing plugin is one clear line, not a traceback."""

from __future__ import annotations

import importlib.metadata
import json
import subprocess
import sys
import sysconfig
import textwrap
from pathlib import Path

import pytest
from conftest import STALL_GRACE

from eva_missions.manifest import Arg, Manifest
from eva_missions.registry import NODE_GROUP, SKILL_GROUP, PluginError, load_registry

ROOT = Path(__file__).resolve().parent.parent
PLUGIN = ROOT / "examples" / "eva-lighting-plugin"
MISSION = PLUGIN / "missions" / "lit_patrol.yaml"
TIMEOUT_S = 120

pytestmark = pytest.mark.xdist_group("plugin_venv")


def _run(python: Path | str, *args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    if args and args[0] == "run":
        args = (*args, *STALL_GRACE)
    return subprocess.run(
        [str(python), "-m", "eva_missions.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
    )


@pytest.fixture(scope="module")
def plugin_env(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh virtual environment that sees this environment's packages (Eva and its
    dependencies) through a .pth file, with the example plugin installed into it."""
    env = tmp_path_factory.mktemp("plugin-env")
    subprocess.run([sys.executable, "-m", "venv", str(env)], check=True, timeout=TIMEOUT_S)
    python = env / "bin" / "python"
    purelib = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True,
        text=True,
        check=True,
        timeout=TIMEOUT_S,
    ).stdout.strip()
    ours = sysconfig.get_paths()["purelib"]
    # addsitedir (not a bare path line) so that the .pth files there (Eva's editable
    # install) are processed too.
    (Path(purelib) / "eva_project.pth").write_text(f"import site; site.addsitedir({ours!r})\n")
    build = env / "build"
    install = subprocess.run(
        [
            str(python),
            "-m",
            "pip",
            "install",
            "-q",
            "--no-deps",
            "--no-build-isolation",
            "--no-index",
            str(PLUGIN),
        ],
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
        cwd=env,
        env={
            "PATH": "/usr/bin:/bin",
            "HOME": str(env),
            "TMPDIR": str(env),
            "PIP_CACHE_DIR": str(build),
        },
    )
    assert install.returncode == 0, install.stderr
    return python


def test_the_plugin_is_not_part_of_eva(tmp_path: Path) -> None:
    result = _run(sys.executable, "validate", str(MISSION), cwd=tmp_path)
    assert result.returncode == 2
    assert "unknown node 'cooldown'" in result.stderr


def test_plugin_skill_is_listed_documented_and_in_the_schema(
    plugin_env: Path, tmp_path: Path
) -> None:
    table = _run(plugin_env, "skills", cwd=tmp_path)
    assert table.returncode == 0, table.stderr
    assert "check_lighting" in table.stdout
    docs = _run(plugin_env, "skills", "--markdown", cwd=tmp_path)
    assert "### `check_lighting`" in docs.stdout
    assert "eva-lighting-plugin" in docs.stdout  # where a plugin's skill comes from
    schema = json.loads(_run(plugin_env, "schema", cwd=tmp_path).stdout)
    text = json.dumps(schema)
    assert '"check_lighting"' in text and '"min_brightness"' in text
    assert '"cooldown"' in text


def test_plugin_mission_validates(plugin_env: Path, tmp_path: Path) -> None:
    result = _run(plugin_env, "validate", str(MISSION), cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    bad = tmp_path / "bad.yaml"
    bad.write_text(MISSION.read_text().replace("min_brightness: 20", "min_brightness: 300"))
    result = _run(plugin_env, "validate", str(bad), cwd=tmp_path)
    assert result.returncode == 2
    assert "bad.yaml:" in result.stderr and "min_brightness" in result.stderr


def test_plugin_skill_and_node_run_in_a_mission(plugin_env: Path, tmp_path: Path) -> None:
    report = tmp_path / "report"
    result = _run(plugin_env, "run", str(MISSION), "--report", str(report), cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    events = json.loads((report / "report.json").read_text())["events"]
    started = [e["node"] for e in events if e["type"] == "skill_start"]
    # cooldown let the check run before the first leg only; every leg was driven.
    assert started.count("check_lighting") == 1
    assert started.count("navigate") == 3
    checked = [e for e in events if e["type"] == "lighting_checked"]
    assert len(checked) == 1 and checked[0]["detail"]["brightness"] > 20


def test_plugin_skill_fails_with_its_own_reason(plugin_env: Path, tmp_path: Path) -> None:
    dark = tmp_path / "dark.yaml"
    dark.write_text(
        textwrap.dedent("""\
        mission: dark
        root: {check_lighting: {min_brightness: 254}}
    """)
    )
    report = tmp_path / "report"
    result = _run(plugin_env, "run", str(dark), "--report", str(report), cwd=tmp_path)
    assert result.returncode == 1
    assert "too_dark" in result.stdout + result.stderr
    assert json.loads((report / "report.json").read_text())["reason"] == "too_dark"


# ------------------------------------------------------------------ registry errors


def _points(**groups: list[tuple[str, str]]):  # type: ignore[no-untyped-def]
    made = {
        SKILL_GROUP: [
            importlib.metadata.EntryPoint(n, v, SKILL_GROUP) for n, v in groups.get("skills", [])
        ],
        NODE_GROUP: [
            importlib.metadata.EntryPoint(n, v, NODE_GROUP) for n, v in groups.get("nodes", [])
        ],
    }
    return lambda group: made[group]


CORE = [("sequence", "eva_missions.language.builders:build_sequence")]


def test_a_plugin_that_cannot_be_imported_is_named() -> None:
    select = _points(nodes=CORE, skills=[("ghost", "no_such_module:Ghost")])
    with pytest.raises(PluginError) as caught:
        load_registry(select)
    message = str(caught.value)
    assert "skill plugin 'ghost'" in message and "no_such_module:Ghost" in message
    assert "ModuleNotFoundError" in message and "\n" not in message


def test_a_name_registered_twice_is_refused() -> None:
    navigate = ("navigate", "skills.navigate:Navigate")
    select = _points(nodes=CORE, skills=[navigate, navigate])
    with pytest.raises(PluginError, match="'navigate' is registered twice"):
        load_registry(select)


def test_entry_point_name_must_match_the_manifest() -> None:
    select = _points(nodes=CORE, skills=[("drive", "skills.navigate:Navigate")])
    with pytest.raises(PluginError, match="manifest is named 'navigate'"):
        load_registry(select)


def test_an_install_without_eva_entry_points_says_so() -> None:
    with pytest.raises(PluginError, match="entry points are missing"):
        load_registry(_points())


def test_registry_with_skills_leaves_the_original_alone() -> None:
    base = load_registry(_points(nodes=CORE))
    extra = Manifest("extra", "x", (Arg("a", "int", 1),), factory=object)
    grown = base.with_skills([extra])
    assert "extra" in grown.skills and "extra" not in base.skills
    with pytest.raises(PluginError, match="has no factory"):
        base.with_skills([Manifest("bare", "x")])
