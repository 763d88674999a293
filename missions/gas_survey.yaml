# Mode 2: drive to survey goals (a parameter list, then any goals sent while it runs
# with `eva goto X Y`), read the gas detector all the way, look for the cold plume with
# the IR camera at each goal, and end with the gas map (Kernel DM+V), its source
# estimate and the IR leak estimate in the report.
mission: gas_survey
description: Map the gas and locate the leak from the robot's detector and IR camera.
params:
  goals:
    type: route
    default: [[-0.3, 0.5], [-0.9, 1.9], [0.0, 2.4], [-0.5, 0.2]]
  idle_s: {type: float, default: 0.0, min: 0.0, unit: s, doc: wait this long for `eva goto` goals at the end}
root:
  sequence:
    - parallel:
        # the survey decides, its success or its first failure; record_gas, which never
        # ends by itself, runs beside it all the way
        policy: {n: 1, failures: 1}
        children:
          - sequence:
              - for_each:
                  items: $goals
                  as: goal
                  do:
                    sequence:
                      - navigate: {goal: $goal, tolerance: 0.15}
                      - ir_scan: {turn: 360, step: 30}
              - goto_queue: {idle_s: $idle_s}
          - record_gas: {}
    - gas_map: {output: gas}
