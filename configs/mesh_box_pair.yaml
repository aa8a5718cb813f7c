# Two free contacts on configs/objects/box.stl (docs/meshes.md), started at the centres of two
# adjacent faces (+x and +y), under unit robustness. On a face the gradient cannot see across
# the box's edges, and both contacts stall at edges (error 6.24); the Object Prerogative then
# carries a contact across a crease and descends from there. They end on opposite faces, the
# ±y faces' centres to within 0.1 mm: the antipodal pair, rank 5, error 7.10 → 2.00001 in 34
# iterations (the 11th is the crossing).
name: mesh_box_pair
description: Two contacts on adjacent faces of the box migrate to opposite faces
object: {shape: mesh, file: objects/box.stl, friction: 0.5}
task: {robustness: [1, 1, 1, 1, 1, 1]}
contacts:
  - {name: a, start: {point: [0.04, 0.0, 0.0]}}
  - {name: b, start: {point: [0.0, 0.03, 0.0]}}
conditioning: {max_iterations: 500, tolerance: 1.0e-9}
hardware: none
