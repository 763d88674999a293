mission: bad
root:
  follow_route: {waypoints: [[1, 2]], on_unreachable: cry}
