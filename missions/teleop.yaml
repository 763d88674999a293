# Mode 1: the operator drives (`eva teleop`, key t to take over) and watches the
# camera; `eva capture` saves a frame into the report's photos/. Ends after `duration`
# sim seconds or with `eva cancel`.
mission: teleop
description: Operator teleoperation with camera frames saved on request.
params:
  duration: {type: float, default: 3600.0, min: 1.0, unit: s}
  camera: {type: enum, choices: [rgb, ir], default: rgb}
root:
  parallel:
    policy: one
    children:
      - wait: $duration
      - save_frames: {camera: $camera}
