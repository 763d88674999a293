# The VG12 room with two objects that are not in the map (a box and a cylinder of the
# original experiments) and the brief's gas leak: the demo world of obstacle inspection.
version: 1
name: vg12_obstacles
map: ../vg12/map.yaml
robot: {start: [0.0, 0.0, 0.0]}
lidar: standard
dock: [-0.5, 2.4, 0.0]
obstacles:
  - {shape: box, center: [2.0, -1.7], size: [0.31, 0.40], yaw: 0.3, height: 0.35, color: [200, 60, 40]}
  - {shape: cylinder, center: [4.5, 0.1], radius: 0.10, height: 0.40, color: [40, 90, 220]}
gas_leaks:
  - {center: [-1.5, 1.0], spread: 2.0, noise: 0.5}
gas_detectors:
  - {id: gd-1, position: [0.15, 0.84]}
