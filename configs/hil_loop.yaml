# The control loop without hardware and without physics: the hoop task on emulated Dynamixel PRO buses (servo
# emulators on pseudo-terminals, first-order servos that move nothing), so the serial driver and the wall-clock
# runtime run exactly as on the robot. There is no ball here: every rollout costs the empty trail's penalty;
# this experiment checks the driver, the 250 Hz loop, the barrier and the learning loop on the wall clock
# (~0.8 s per rollout), it does not learn. Hence 3 generations. The learning twin is configs/hil_hoop.yaml.
name: hil_loop
description: Hoop task on emulated Dynamixel PRO buses (wall clock, pty; no physics, no ball, checks the loop)
seed: 1
generations: 3
task:
  kind: hoop
  hoop: {center: [1.5, 0.0, 1.7], radius: 0.25}
  ball: {radius: 0.13, mass: 0.25}
demonstration:
  path: ../data/demo_throw.csv
policy:
  codec: mirrored
optimizer:
  name: cmaes
  sigma0: 1.0
evaluator:
  name: inline
backend:
  name: dynamixel
  left: {emulate: true}   # a servo-bus emulator on a pty per arm (docs/dynamixel.md)
  right: {emulate: true}
  baud: 3000000
  timeout: 0.05           # the emulator is a Python thread on a shared host (10 ms is the default for the robot)
runtime:
  on_shutdown: hold
