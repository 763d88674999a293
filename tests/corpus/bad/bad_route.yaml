mission: bad
root:
  follow_route: {waypoints: [[1]]}
