# fig10 on a triangle mesh: the Utah/MIT hand's four fingers on the paper's 4 in cylinder as a
# 256-segment mesh (configs/objects/cylinder.stl, docs/meshes.md). The contacts start where
# fig10's do (index, middle and ring at u = 90°, 3 cm apart; the thumb opposite), given as
# points; the links' clearance comes from the mesh's signed-distance grid (cached). It
# converges in 32 iterations with every finger reaching, to error 0.01206 (fig10 on the analytic
# cylinder: 0.01208 in 32).
name: mesh_cylinder_hand
description: Four-fingered grasp of the mesh cylinder, Utah/MIT hand (fig10 on a mesh)
object: {shape: mesh, file: objects/cylinder.stl, friction: 0.5}
task: {robustness: [1, 1, 1, 1, 1, 1]}
contacts:
  - {name: c_index, finger: index, start: {point: [0.0, 0.0508, 0.03]}}
  - {name: c_middle, finger: middle, start: {point: [0.0, 0.0508, 0.0]}}
  - {name: c_ring, finger: ring, start: {point: [0.0, 0.0508, -0.03]}}
  - {name: c_thumb, finger: thumb, start: {point: [0.0, -0.0508, 0.0]}}
hand:
  model: utah_mit
  frame: {position: [-0.085, -0.135, 0.0], rpy_deg: [90, 0, 90]}   # palm faces +x_O, fingers along +y_O
  clearance: 0.003
conditioning: {max_iterations: 500, tolerance: 1.0e-9}
hardware: none
