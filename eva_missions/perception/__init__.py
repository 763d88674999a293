"""Perception algorithms of the mission executive, pure functions of sensor data.

``occupancy`` (log-odds grid, vectorised ray tracing); new-obstacle detection:
``obstacles`` (pick a detector by name, removed objects), ``obstacle_common`` (the
obstacle record, morphology, tracking), ``obstacle_baseline`` (the original pipeline),
``expected_range`` (the better method) and ``scan_matching`` (scan-to-map alignment);
``outline`` (shape fits and the outline after circling), ``gas_map`` and ``ir``.
Modules are imported directly (``from eva_missions.perception.obstacles import ...``),
so that importing one does not pull in the others.
"""
