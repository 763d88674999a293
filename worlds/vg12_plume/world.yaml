# The VG12 room with a leak whose gas a slow draft carries away: the simulator's filament
# plume (puffs that drift along +x at 0.15 m/s with a meandering direction, spread by
# turbulence, read by a detector that rises in 2 s and recovers in 8 s; docs/simulator.md),
# not the cone of the brief. A survey maps it downwind of the leak; missions/gas_locate.yaml
# searches from there to the leak.
version: 1
name: vg12_plume
map: ../vg12/map.yaml
robot: {start: [0.0, 0.0, 0.0]}
lidar: standard
dock: [-0.5, 2.4, 0.0]
gas_leaks:
  - {center: [1.944, -1.676], spread: 2.0, noise: 0.5, model: filament}
