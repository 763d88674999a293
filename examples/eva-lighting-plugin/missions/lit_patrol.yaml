# Uses both of the plugin's additions: the `check_lighting` skill and the `cooldown`
# node. Three short legs; the light is checked before the first and, since the check
# cools down for 1000 s, not again.
mission: lit_patrol
description: Check the light (at most once every 1000 s) before each leg of a short route.
params:
  legs:
    type: route
    default: [[0.8, 0.0], [0.8, 0.6], [0.0, 0.0]]
root:
  for_each:
    items: $legs
    as: leg
    do:
      sequence:
        - cooldown:
            seconds: 1000
            do: {check_lighting: {min_brightness: 20, output: light}}
        - navigate: {goal: $leg, tolerance: 0.15}
