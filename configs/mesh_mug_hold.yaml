# Hold on a mesh: four fingers of the Utah/MIT hand grasp configs/objects/mug.ply (docs/meshes.md)
# and hold it (0.3 kg) against gravity. Started on the mug's side, away from the handle, the
# contacts migrate until unit robustness (torques 0.5) is met: the index finger onto the rim,
# the ring finger under the bottom, the middle finger and the thumb on opposite sides; error
# 0.058 → 0 in 106 iterations. On the MuJoCo hand the mug is a convex decomposition of the mesh
# (CoACD, cached): `mansoc run configs/mesh_mug_hold.yaml --hardware embedded --sim mujoco`
# holds it; tests/io/test_sim_proxy.py holds it for 10 s. The grasp is the fixed-step steepest
# descent's: the Gauss-Newton descent's (91 iterations) puts the middle finger where, in
# physics, its proximal link meets the mug before its tip (docs/meshes.md).
name: mesh_mug_hold
description: Four-finger grasp of the mug holds its weight
object: {shape: mesh, file: objects/mug.ply, friction: 0.5}
task: {robustness: [1, 1, 1, 0.5, 0.5, 0.5]}
contacts:
  - {name: c_index, finger: index, start: {point: [-0.0043, 0.04, 0.035]}}
  - {name: c_middle, finger: middle, start: {point: [-0.0043, 0.04, 0.005]}}
  - {name: c_ring, finger: ring, start: {point: [-0.0043, 0.04, -0.025]}}
  - {name: c_thumb, finger: thumb, start: {point: [-0.0043, -0.04, 0.005]}}
hand:
  model: utah_mit
  frame: {position: [-0.072, -0.128, 0.005], rpy_deg: [90, 0, 90]}   # palm toward +x_O
  clearance: 0.003
conditioning: {max_iterations: 500, tolerance: 1.0e-9, object_descent: steepest}
actuation:
  motion: hold
  steps: 100
  mass: 0.3
  gravity: [0.0, 0.0, -9.81]      # along the mug's axis
  min_grip: 1.0
hardware: none
