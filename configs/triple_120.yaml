# Three contacts 120° apart on the cylinder's equator meet unit robustness: rank 6, error 0.
name: triple_120
description: Three contacts 120° apart on the 4 in cylinder (a known example in docs/conventions.md, Task error)
object: {shape: cylinder, radius: 0.0508, friction: 0.5}
task: {robustness: [1, 1, 1, 1, 1, 1]}
contacts:
  - {name: c1, start: {u_deg: 0}}
  - {name: c2, start: {u_deg: 120}}
  - {name: c3, start: {u_deg: 240}}
hardware: none
