# Three free contacts on configs/objects/tool.ply (docs/meshes.md), a handle with a head across
# its end: a non-convex part. One contact crosses the head's edge onto its top face: error
# 6.71 → 0.1249 in 30 iterations. The start points lie on the surface.
name: mesh_tool
description: Three contacts on the hammer-like part, uniform robustness
object: {shape: mesh, file: objects/tool.ply, friction: 0.5}
task: {robustness: [1, 1, 1, 1, 1, 1]}
contacts:
  - {name: a, start: {point: [0.05, 0.0, 0.015]}}
  - {name: b, start: {point: [-0.025, 0.0061, 0.007923]}}
  - {name: c, start: {point: [0.006494, -0.006088, 0.007934]}}
conditioning: {max_iterations: 500, tolerance: 1.0e-9}
hardware: none
