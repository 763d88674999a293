# Drive from the start to one goal across the VG12 room.
mission: goto
description: Drive to a goal pose and stop there.
params:
  goal: [4.8, -1.0, 0.0]
root:
  sequence:
    - navigate: {goal: $goal}
