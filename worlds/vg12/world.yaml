# The VG12 test room: the real SLAM map, the robot's start, the dock and the gas scenario
# of the system brief. No obstacles: they are added per test or per benchmark layout.
version: 1
name: vg12
map: map.yaml
robot: {start: [0.0, 0.0, 0.0]}
lidar: standard
dock: [-0.5, 2.4, 0.0]
gas_leaks:
  - {center: [-1.5, 1.0], spread: 2.0, noise: 0.5}
gas_detectors:
  - {id: gd-1, position: [0.15, 0.84]}
