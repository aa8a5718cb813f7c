# Three free contacts on configs/objects/bottle.ply (docs/meshes.md), started around its
# shoulder. They migrate down the body to three sites 120° apart at the height of the centre
# of mass: error 1.40 → 0.1356, the analytic cylinder's triple at 120° (configs/triple_120.yaml:
# 0.1359), in 122 iterations. The start points lie on the surface.
name: mesh_bottle
description: Three contacts on the bottle (a revolved mesh), uniform robustness
object: {shape: mesh, file: objects/bottle.ply, friction: 0.5}
task: {robustness: [1, 1, 1, 1, 1, 1]}
contacts:
  - {name: a, start: {point: [0.035, 0.0, 0.050261]}}
  - {name: b, start: {point: [-0.0175, 0.030311, 0.032476]}}
  - {name: c, start: {point: [-0.017307, -0.029977, 0.05865]}}
conditioning: {max_iterations: 500, tolerance: 1.0e-9}
hardware: none
