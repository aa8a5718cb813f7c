# fig10's grasp at the edge of the PUMA 560's reach: the object is placed so that the arm holds
# the starting hand frame with its wrist (q5) 4° inside its limit. Left alone (world.arm: none)
# the Hand Prerogative turns the hand 10° about its y axis and the wrist would pass the limit by
# 15°; bounded by the arm it takes only frames the arm reaches with the 2° joint margin, and the
# grasp it plans is one the arm executes.
name: edge_of_reach
description: fig10's four-fingered grasp with the hand frame bounded by the arm's reach
object: {shape: cylinder, radius: 0.0508, friction: 0.5}
task: {robustness: [1, 1, 1, 1, 1, 1]}
contacts:
  - {name: c_index, finger: index, start: {u_deg: 90, v: 0.03}}
  - {name: c_middle, finger: middle, start: {u_deg: 90, v: 0.0}}
  - {name: c_ring, finger: ring, start: {u_deg: 90, v: -0.03}}
  - {name: c_thumb, finger: thumb, start: {u_deg: -90, v: 0.0}}
hand:
  model: utah_mit
  frame: {position: [-0.085, -0.135, 0.0], rpy_deg: [90, 0, 90]}
  clearance: 0.003
world:
  arm: puma560
  joint_margin_deg: 2.0
  object: {position: [0.494, -0.065, 1.458], rpy_deg: [90, -24, -170]}   # arm base frame
conditioning: {max_iterations: 500, tolerance: 1.0e-9}
hardware: embedded
