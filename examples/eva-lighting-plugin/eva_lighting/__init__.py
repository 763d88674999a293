"""Example Eva Missions plugin: ``check_lighting`` (a skill) and ``cooldown`` (a node).

Eva finds both through the entry points in this package's pyproject.toml; nothing in
Eva names this package.
"""
