# Mode 4: follow the inspection route, map new obstacles with the LiDAR, photograph
# each one and circle the large ones for a refined outline.
mission: obstacle_inspection
description: Follow the route, find objects that were not there before, photograph them, circle the big ones.
params:
  route:
    type: route
    default: [[1.0, -2.3], [2.75, -0.8], [0, 0], [3.5, 0.25], [4.0, -2.35], [4.8, -1.0], [-0.5, 2.4], [0, 0]]
  photo_radius: {type: float, default: 1.0, min: 0.3, max: 3.0, unit: m}
  circle_above: {type: float, default: 0.35, min: 0.0, unit: m, doc: circle obstacles larger than this}
  method: {type: enum, choices: [expected_range, baseline], default: expected_range}
subtrees:
  inspect:
    params: {target: {type: obstacle}}
    root:
      sequence:
        - fallback:
            - photograph: {target: $target, radius: $photo_radius}
            - log: "could not photograph obstacle {target.id}"
        - fallback:
            - sequence:
                - check: "target.size > circle_above"
                - circle_obstacle: {target: $target}
            - succeed: {}
root:
  sequence:
    - detect_obstacles: {action: start, method: $method}
    - follow_route: {waypoints: $route, on_unreachable: skip, output: checkpoints}
    - detect_obstacles: {action: stop, output: obstacles}
    - for_each: {items: $obstacles, as: obstacle, do: {use: inspect, with: {target: $obstacle}}}
