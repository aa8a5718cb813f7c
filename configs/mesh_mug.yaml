# Three free contacts on configs/objects/mug.ply (docs/meshes.md), a cup with a handle. One
# migrates onto the handle, whose lever arm the others lack: error 5.56 → 0.01556 in 135
# iterations (three contacts 120° apart round a cylinder score 0.136). The start points lie on
# the surface.
name: mesh_mug
description: Three contacts on the mug with its handle, uniform robustness
object: {shape: mesh, file: objects/mug.ply, friction: 0.5}
task: {robustness: [1, 1, 1, 1, 1, 1]}
contacts:
  - {name: a, start: {point: [0.048213, 0.0, 0.04211]}}
  - {name: b, start: {point: [-0.021816, 0.035973, 0.05]}}
  - {name: c, start: {point: [-0.021676, -0.036036, 0.053435]}}
conditioning: {max_iterations: 500, tolerance: 1.0e-9}
hardware: none
