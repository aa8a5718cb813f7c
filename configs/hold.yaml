# Hold: the four-finger grasp of Figure 10 holds the cylinder (0.5 kg) against gravity for 100
# control steps. The Equilibrium Prerogative finds grip forces inside the friction cones with at
# least 1 N of normal force at every contact.
name: hold
description: Four-finger grasp of the 4 in cylinder holds its weight
object: {shape: cylinder, radius: 0.0508, friction: 0.5}
task: {robustness: [1, 1, 1, 0.5, 0.5, 0.5]}   # torques: the grasp can apply 0.9 about y at most
contacts:
  - {name: c_index, finger: index, start: {u_deg: 90, v: 0.03}}
  - {name: c_middle, finger: middle, start: {u_deg: 90, v: 0.0}}
  - {name: c_ring, finger: ring, start: {u_deg: 90, v: -0.03}}
  - {name: c_thumb, finger: thumb, start: {u_deg: -90, v: 0.0}}
hand:
  model: utah_mit
  frame: {position: [-0.085, -0.135, 0.0], rpy_deg: [90, 0, 90]}
  clearance: 0.003
conditioning: {max_iterations: 500, tolerance: 1.0e-9}
actuation:
  motion: hold
  steps: 100
  mass: 0.5
  gravity: [0.0, 0.0, -9.81]      # along the cylinder's axis: friction carries the weight
  min_grip: 1.0
hardware: none
