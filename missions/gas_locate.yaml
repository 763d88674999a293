# Mode 2 to the source: survey the room reading the gas detector, map the gas (Kernel
# DM+V), then search from the map's estimate for the place where the gas is strongest
# (gas_search: rings of places around the estimate, a dwell at each, the ring moved to
# the strongest and shrunk). A survey alone places a plume's source where the route
# crossed it, often a metre or more downwind; the search measures next to it.
mission: gas_locate
description: Survey the gas, then search from the map's estimate to the leak.
params:
  goals:
    type: route
    default: [[1.0, -2.3], [2.75, -0.8], [0.0, 0.0], [3.5, 0.25], [4.0, -2.35], [4.8, -1.0], [-0.5, 2.4], [0.0, 0.0]]
  dwell: {type: float, default: 8.0, min: 0.5, unit: s, doc: reading time at each place of the search}
root:
  sequence:
    - parallel:
        # the survey decides, its success or its first failure; record_gas, which never
        # ends by itself, runs beside it all the way
        policy: {n: 1, failures: 1}
        children:
          - for_each:
              items: $goals
              as: goal
              do:
                navigate: {goal: $goal, tolerance: 0.15}
          - record_gas: {}
    - gas_map: {output: gas}
    - gas_search: {dwell: $dwell, output: source}
