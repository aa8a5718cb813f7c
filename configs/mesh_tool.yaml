# Three free contacts on configs/objects/tool.ply (docs/meshes.md), a handle with a head across
# its end: a non-convex part. One contact starts on the head's top, two on the handle. Where the
# gradient stalls (iteration 15, error 0.0949) the head's contact is carried over the head's
# near edge and, descended, walks back onto the top 19 mm nearer the handle: error 6.49 →
# 0.0879 in 18 iterations. The start points lie on the surface.
name: mesh_tool
description: Three contacts on the hammer-like part, uniform robustness
object: {shape: mesh, file: objects/tool.ply, friction: 0.5}
task: {robustness: [1, 1, 1, 1, 1, 1]}
contacts:
  - {name: a, start: {point: [0.05, 0.0, 0.015]}}
  - {name: b, start: {point: [-0.12, 0.0061, 0.007923]}}
  - {name: c, start: {point: [0.006494, -0.006088, 0.007934]}}
conditioning: {max_iterations: 500, tolerance: 1.0e-9}
hardware: none
