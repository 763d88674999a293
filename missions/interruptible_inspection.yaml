# Mode 5: the obstacle inspection of mode 4, which the operator can take over at any
# moment (`eva teleop`, key t) and hand back; the route then resumes at the checkpoint
# it was chasing.
mission: interruptible_inspection
description: Obstacle inspection that pauses while the operator holds teleop takeover.
teleop_override: true
params:
  route:
    type: route
    default: [[1.0, -2.3], [2.75, -0.8], [0, 0], [3.5, 0.25], [4.0, -2.35], [4.8, -1.0], [-0.5, 2.4], [0, 0]]
  photo_radius: {type: float, default: 1.0, min: 0.3, max: 3.0, unit: m}
root:
  include: obstacle_inspection.yaml
  with: {route: $route, photo_radius: $photo_radius}
