"""Eva's skill leaves, one per module, on one base class (``skills.base``).

Importing this package registers nothing: each skill is an entry point of the group
``eva_missions.skills`` in pyproject.toml, the same way a plugin's skills are.
"""
