# Three robots in the VG12 room, well apart near three of its corners: alpha at the top
# of the west arm by the room's dock, bravo at the east end, charlie in the south-west.
# Each has a dock of its own; the gas scenario is vg12's. `eva sim --world
# worlds/vg12_fleet --speed 5` serves them as eva/alpha, eva/bravo and eva/charlie.
version: 1
name: vg12_fleet
map: ../vg12/map.yaml
lidar: standard
robots:
  - {name: alpha, start: [-0.5, 1.9, -1.5708], dock: [-0.5, 2.4, 0.0]}
  - {name: bravo, start: [4.8, -0.3, 3.1416], dock: [4.8, 0.3, 0.0]}
  - {name: charlie, start: [1.0, -2.3, 1.5708], dock: [2.0, -2.3, 0.0]}
gas_leaks:
  - {center: [-1.5, 1.0], spread: 2.0, noise: 0.5}
gas_detectors:
  - {id: gd-1, position: [0.15, 0.84]}
