# The VG12 room with the objects of vg12_obstacles and a leak near the mounted detector:
# the demo world of the alarm response (README, mode 3). The leak is 1.3 m from gd-1,
# which then reads about 34, above gas_alarm_response's threshold of 20. (The brief's
# leak at (-1.5, 1.0) is 1.66 m away and reads 17 there: below the threshold, as the
# original's alarms were not, and no alarm comes in vg12 or vg12_obstacles.)
version: 1
name: vg12_alarm
map: ../vg12/map.yaml
robot: {start: [0.0, 0.0, 0.0]}
lidar: standard
dock: [-0.5, 2.4, 0.0]
obstacles:
  - {shape: box, center: [2.0, -1.7], size: [0.31, 0.40], yaw: 0.3, height: 0.35, color: [200, 60, 40]}
  - {shape: cylinder, center: [4.5, 0.1], radius: 0.10, height: 0.40, color: [40, 90, 220]}
gas_leaks:
  - {center: [1.3, 0.2], spread: 2.0, noise: 0.5}
gas_detectors:
  - {id: gd-1, position: [0.15, 0.84]}
