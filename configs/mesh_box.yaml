# Three free contacts on configs/objects/box.stl (docs/meshes.md), 80 × 60 × 50 mm, started on
# three faces. They stay on their faces (the crease angle keeps the faces flat and a contact
# stops at an edge): the +x face's centre and the ±y faces, error 7.02 → 0.1165 in 71 iterations.
name: mesh_box
description: Three contacts on the box, uniform robustness
object: {shape: mesh, file: objects/box.stl, friction: 0.5}
task: {robustness: [1, 1, 1, 1, 1, 1]}
contacts:
  - {name: a, start: {point: [0.05, 0.0, 0.05]}}
  - {name: b, start: {point: [-0.025, 0.043, 0.05]}}
  - {name: c, start: {point: [-0.025, -0.043, 0.06]}}
conditioning: {max_iterations: 500, tolerance: 1.0e-9}
hardware: none
