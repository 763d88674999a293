# Follow the VG12 inspection route of the system brief once.
mission: route
description: Visit the inspection checkpoints in order; skip one that cannot be reached.
params:
  route: [[1.0, -2.3], [2.75, -0.8], [0, 0], [3.5, 0.25], [4.0, -2.35], [4.8, -1.0], [-0.5, 2.4], [0, 0]]
root:
  sequence:
    - follow_route: {waypoints: $route, on_unreachable: skip, output: checkpoints}
