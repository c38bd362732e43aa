# Hardware in the loop without hardware: the hoop task on the emulated Dynamixel PRO bus (servo emulator
# on a pseudo-terminal), so the serial driver and the wall-clock runtime run exactly as on the robot.
name: hil_hoop
description: Hoop task on the emulated Dynamixel PRO bus (wall clock, pty)
seed: 1
generations: 48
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
runtime:
  on_shutdown: hold
