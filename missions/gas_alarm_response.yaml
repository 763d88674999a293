# Mode 3: a mounted detector alarms; drive to a free stand-off pose near it, measure
# independently, and confirm or dismiss. Started by `eva watch` (the trigger below) or
# by hand: eva run missions/gas_alarm_response.yaml --param 'alarm={detector: gd-1, position: [0.15, 0.84], level: 25}'
mission: gas_alarm_response
description: Confirm or dismiss a mounted gas detector's alarm with the robot's own detector.
triggers:
  - gas_alarm: {detectors: ["*"], threshold: 20.0}   # held above for 5 s (the default)
params:
  alarm:
    type: dict
    default: {detector: gd-1, position: [0.15, 0.84], level: 0.0, raised_at: 0.0}
    doc: the alarm that started the mission (filled in by eva watch)
  standoff: {type: float, default: 0.5, min: 0.2, max: 2.0, unit: m, doc: distance from the detector}
  confirm_level: {type: float, default: 5.0, min: 0.0, doc: mean level that confirms gas (noise alone averages below 1)}
  samples: {type: int, default: 10, min: 3, max: 100, doc: readings averaged}
root:
  sequence:
    - log: "alarm from {alarm.detector} at level {alarm.level}: going to measure"
    - approach: {target: $alarm.position, radius: $standoff}
    - gas_check: {samples: $samples, threshold: $confirm_level, output: measurement}
    - fallback:
        - sequence:
            - check: "measurement.above"
            - set: {outcome: confirmed}
            - log: "confirmed: measured {measurement.mean} (detector said {alarm.level})"
        - sequence:
            - set: {outcome: dismissed}
            - log: "dismissed: measured {measurement.mean} (detector said {alarm.level})"
