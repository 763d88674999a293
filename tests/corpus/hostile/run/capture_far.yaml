# a camera target a thousand kilometres away: sampling the line to it took gigabytes
mission: capture_far
root:
  sequence:
    - capture: {target: [1.0e+6, 1.0]}
