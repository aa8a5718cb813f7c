# The Utah/MIT Dextrous Hand as data: finger kinematics and mounts on the palm.
#
# ASSUMPTIONS. No public table of the real hand's dimensions exists, so these are human-like
# values at about 1.5x an adult human hand (the Utah/MIT hand is roughly that size):
#   - a human index finger's phalanges are about 45, 25 and 23 mm (proximal, medial, distal to
#     the tip); x1.5 gives L1 = 65 mm, L2 = 40 mm, L3 = 35 mm; the abduction axis sits 10 mm
#     behind the first flexion axis (a0), as on the real hand's knuckle.
#   - joint ranges: abduction ±30°, proximal flexion −20°..90°, medial 0°..100°, distal 0°..90°;
#     the nominal posture is the middle of each range (0°, 35°, 50°, 45°), so the raised-cosine
#     weight reaches 0 only when all four joints sit at a limit together.
#   - all four digits share these kinematics (the real thumb is a finger on a different mount).
#   - the three fingers are mounted 30 mm apart (1.5x a human's 20 mm) at the palm's distal edge;
#     the thumb is mounted at the palm's proximal end, pointing out of the palm (+z_H), curling
#     toward the fingers (+x_H), so it opposes them.
#
#   - for physics (the MuJoCo hand proxy, `body:` below): links are capsules of 3 mm radius (the
#     hand's default clearance, so a fingertip planned 3 mm out from the surface touches it),
#     30/20/15 g proximal to distal; joint torques at most 2.0, 2.5, 1.5 and 1.0 N·m (abduction,
#     proximal, medial, distal flexion: about 15 N at the fingertip of a straight finger, the
#     order of the real hand's tendon-driven fingers), joint damping 0.02 N·m·s/rad.
#
# FRAMES. Hand frame H on the palm: x_H toward the fingers (distal), z_H out of the palm's
# grasping side, y_H = z_H × x_H. A finger's base frame F has x_F along the extended finger and
# z_F the side it curls toward. Lengths in metres, angles in degrees (keys ending in _deg).
name: utah_mit
description: Utah/MIT Dextrous Hand (four 4-DOF digits), human-like dimensions at 1.5x
palm_size: [0.110, 0.100, 0.030]     # length along x_H, width along y_H, thickness (drawing)
finger:
  links: [0.065, 0.040, 0.035]
  abduction_offset: 0.010
  joint_min_deg: [-30, -20, 0, 0]
  joint_max_deg: [30, 90, 100, 90]
  joint_nominal_deg: [0, 35, 50, 45]
fingers:
  - name: index
    mount: {position: [0.090, 0.030, 0.0], rpy_deg: [0, 0, 0]}
  - name: middle
    mount: {position: [0.090, 0.000, 0.0], rpy_deg: [0, 0, 0]}
  - name: ring
    mount: {position: [0.090, -0.030, 0.0], rpy_deg: [0, 0, 0]}
  - name: thumb
    mount: {position: [0.000, 0.000, 0.0], rpy_deg: [180, -90, 0]}
body:
  link_radius: 0.003
  link_mass: [0.030, 0.020, 0.015]
  joint_torque_max: [2.0, 2.5, 1.5, 1.0]
  joint_damping: 0.02
