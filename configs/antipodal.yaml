# Two antipodal contacts on the paper's 4 in (0.1016 m) diameter cylinder, μ = 0.5, unit
# robustness on all six axes. The pair cannot resist a torque about the line joining them:
# rank 5, task error 2.0 (the ±tx requirements), epsilon 0.
name: antipodal
description: Antipodal pair on the 4 in cylinder (a known example in docs/conventions.md, Task error)
object: {shape: cylinder, radius: 0.0508, friction: 0.5}
task: {robustness: [1, 1, 1, 1, 1, 1], load: [0, 0, 0, 0, 0, 0]}
contacts:
  - {name: c1, start: {u_deg: 0, v: 0.0}}
  - {name: c2, start: {u_deg: 180, v: 0.0}}
hardware: none
