# fig5 on a triangle mesh: the paper's 4 in cylinder as a 256-segment mesh
# (configs/objects/cylinder.stl, docs/meshes.md). One contact is fixed; the other, started at
# 60° and 2 cm up, migrates over the mesh (walked across its faces) to the antipodal site,
# error 2.0 — as on the analytic cylinder (configs/fig5_two_sites.yaml).
name: mesh_cylinder
description: Two sites on the mesh cylinder, one fixed, uniform robustness (fig5 on a mesh)
object: {shape: mesh, file: objects/cylinder.stl, friction: 0.5}
task: {robustness: [1, 1, 1, 1, 1, 1]}
contacts:
  - {name: fixed, start: {point: [0.0508, 0.0, 0.0]}, fixed: true}
  - {name: moving, start: {point: [0.0254, 0.0439941, 0.02]}}
conditioning: {max_iterations: 500, tolerance: 1.0e-9}
hardware: none
