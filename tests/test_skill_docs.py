"""docs/skills.md is generated from the manifests and must be up to date."""

from __future__ import annotations

from conftest import ROOT

from eva_missions.registry import skill_registry
from eva_missions.skill_docs import skills_markdown

EXPECTED_SKILLS = {
    "navigate",
    "follow_route",
    "detect_obstacles",
    "photograph",
    "circle_obstacle",
    "gas_check",
    "ir_scan",
    "recovery",
    "return_to_dock",
    "dock",
    "ask_operator",
    "approach",
}


def test_docs_skills_md_matches_the_manifests() -> None:
    assert (ROOT / "docs" / "skills.md").read_text() == skills_markdown(), (
        "regenerate it: eva skills --markdown > docs/skills.md"
    )


def test_every_skill_of_the_issue_is_registered_with_failure_reasons() -> None:
    registry = skill_registry()
    assert EXPECTED_SKILLS <= set(registry)
    for name in EXPECTED_SKILLS:
        assert registry[name].failure_reasons, name
