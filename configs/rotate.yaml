# Rotate: turn the cylinder 180° about its axis with the four fingers (finger gaiting). The hand
# is under the object (gravity along +y_O, toward the fingers), so the three fingers can carry the
# weight while the thumb is off. Each finger follows its contact for about 60° of the turn, the
# thumb for about 100°; when one leaves the conditioning envelope, Actuation is interrupted and
# Conditioning lifts it — a subset of the other contacts that passes the robustness test holds
# the object meanwhile — and places it again where it has the most travel left. When no subset
# can hold without the finger (the thumb, with the fingers bunched), another finger is first
# moved to make way. Rubber fingertip pads: μ = 1.
name: rotate
description: Rotate the cylinder 180 deg about its axis by finger gaiting
object: {shape: cylinder, radius: 0.0508, friction: 1.0}
# Robust along the axis and about the two axes across it; in the plane the weight is what counts
# (the Equilibrium Prerogative checks it), and one-sided fingers cannot resist a pull.
# The paper's formula: under the distance error three contacts within a half circle cannot apply
# a pure fz at all, so this gait's held subsets fail it (docs/scenarios.md says why and what is
# left).
task: {robustness: [0, 0, 0.2, 0.1, 0.1, 0], error: paper}
contacts:
  - {name: c_index, finger: index, start: {u_deg: 85, v: 0.03}}
  - {name: c_middle, finger: middle, start: {u_deg: 105, v: 0.0}}
  - {name: c_ring, finger: ring, start: {u_deg: 125, v: -0.03}}
  - {name: c_thumb, finger: thumb, start: {u_deg: -150, v: 0.0}}
hand:
  model: utah_mit
  frame: {position: [-0.085, -0.135, 0.0], rpy_deg: [90, 0, 90]}
  clearance: 0.003
conditioning: {max_iterations: 500, tolerance: 1.0e-4}
actuation:
  motion: rotate
  angle_deg: 180
  step_deg: 1.0
  mass: 0.5
  gravity: [-4.146, 8.891, 0.0]  # 9.81 m/s² at 115° in the plane: the hand tilted 25°
  min_grip: 2.0
  cone_margin: 0.2
  held_grip: 1.0
  held_tilt_deg: 2.0  # three fingers along a helix balance the weight in one direction only
  max_regrasps: 40
  # A simulated hand's object jerks at up to ~55 mm/s for ~10 ms when the whole grasp grips again
  # after a placement (a millimetre, the grasp not lost); a slip goes on past 80 mm/s.
  envelope: {max_slip_mm: 15, max_slip_speed_mm_s: 80, min_index: 1.5e-4, min_joint_weight: 0.05, max_error: 1.0e-4}
execution: {stiffness: 1000, track_every: 1}  # stiff enough that a lagging turn does not run away (docs/scenarios.md)
hardware: none
