# Three free contacts on configs/objects/box.stl (docs/meshes.md), 80 × 60 × 50 mm, started on
# three faces, 5 mm below the top edge. The +x contact crosses onto the +y face beside its edge
# (the gradient on a face cannot see across the box's edges; the Object Prerogative carries it
# over), the others end at the −x / +y edge and on the −y face: error 1.14 → 0.0922 in 74
# iterations.
name: mesh_box
description: Three contacts on the box, uniform robustness
object: {shape: mesh, file: objects/box.stl, friction: 0.5}
task: {robustness: [1, 1, 1, 1, 1, 1]}
contacts:
  - {name: a, start: {point: [0.04, -0.003333, 0.02]}}
  - {name: b, start: {point: [-0.027671, 0.03, 0.02]}}
  - {name: c, start: {point: [-0.013425, -0.03, 0.02]}}
conditioning: {max_iterations: 500, tolerance: 1.0e-9}
hardware: none
