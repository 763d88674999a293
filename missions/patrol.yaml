# Patrol: repeat the inspection route until stopped. A low battery sends the robot to
# the dock to charge, and so does losing contact with the operator side (no command and
# no `eva monitor` / `eva teleop` heartbeat for comms_timeout); the patrol then goes on
# where it was.
mission: patrol
description: Repeat the inspection route; dock on low battery or lost operator contact.
params:
  route:
    type: route
    default: [[1.0, -2.3], [2.75, -0.8], [0, 0], [3.5, 0.25], [4.0, -2.35], [4.8, -1.0], [-0.5, 2.4], [0, 0]]
  laps: {type: int, default: -1, min: -1, doc: laps to drive (-1 until stopped)}
  battery_low: {type: float, default: 0.2, min: 0.0, max: 1.0, doc: dock below this level}
  charge_to: {type: float, default: 1.0, min: 0.05, max: 1.0, doc: charge up to this level}
  comms_timeout: {type: float, default: 600.0, min: 1.0, unit: s, doc: dock after this long without operator contact}
guards:
  - when: "battery < battery_low"
    do: {return_to_dock: {until: $charge_to}}
  - when: "comms_age > comms_timeout"
    do: {return_to_dock: {charge: false}}
root:
  repeat:
    times: $laps
    do:
      follow_route: {waypoints: $route, on_unreachable: skip, output: lap}
