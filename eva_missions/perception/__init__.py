"""Perception algorithms of the mission executive, pure functions of sensor data.

``occupancy`` (log-odds grid, vectorised ray tracing), ``obstacles`` (new-obstacle
detection: the original baseline and the expected-range method, removed objects),
``outline`` (shape fits and the outline after circling), ``gas_map`` and ``ir``.
Modules are imported directly (``from eva_missions.perception.obstacles import ...``),
so that importing one does not pull in the others.
"""
