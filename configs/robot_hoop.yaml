# The seed's §5.4: the hoop task on the real robot (two Manipulator-H arms on Dynamixel PRO servos),
# rewards from the Kinect ball tracker. Sequential rollouts; a person or the tracker confirms the ball is
# back on its stand. Real robot: ball 200 g, hoop radius 0.16 m.
name: robot_hoop
description: Hoop task on the real robot (Dynamixel PRO, Kinect v2 tracker, seed §5.4)
seed: 1
generations: 36
task:
  kind: hoop
  hoop: {center: [1.5, 0.0, 1.7], radius: 0.16}
  ball: {radius: 0.13, mass: 0.20}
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
  left: {port: /dev/ttyUSB0}   # one RS-485 chain per arm; FTDI latency_timer 1 ms (docs/dynamixel.md)
  right: {port: /dev/ttyUSB1}
  baud: 3000000                 # the seed's "300000 bps" read as 3 Mbps (not a PRO rate otherwise)
  return_delay: 0
sensors:
  tracker:
    name: hsv
runtime:
  on_shutdown: torque_off
