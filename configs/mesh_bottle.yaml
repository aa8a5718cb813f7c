# Three free contacts on configs/objects/bottle.ply (docs/meshes.md), started around its
# shoulder. They migrate down the body to three sites 120° apart at the height of the centre
# of mass: error 0.1357, the analytic cylinder's triple at 120° (configs/triple_120.yaml: 0.1359),
# in 114 iterations.
name: mesh_bottle
description: Three contacts on the bottle (a revolved mesh), uniform robustness
object: {shape: mesh, file: objects/bottle.ply, friction: 0.5}
task: {robustness: [1, 1, 1, 1, 1, 1]}
contacts:
  - {name: a, start: {point: [0.05, 0.0, 0.05]}}
  - {name: b, start: {point: [-0.025, 0.043, 0.05]}}
  - {name: c, start: {point: [-0.025, -0.043, 0.06]}}
conditioning: {max_iterations: 500, tolerance: 1.0e-9}
hardware: none
