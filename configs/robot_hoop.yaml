# The seed's §5.4: the hoop task on the real robot (two Manipulator-H arms on Dynamixel PRO servos),
# rewards from the Kinect ball tracker. Sequential rollouts; each one picks the ball from its stand (seed §4.3),
# checks it is held, throws, and asks the operator whenever a person is needed (docs/robot.md).
# Real robot: ball 200 g, hoop radius 0.16 m.
#   hilrt run configs/robot_hoop.yaml --dry-run              # first: nothing moves (docs/robot.md checklist)
#   hilrt run configs/robot_hoop.yaml                        # the robot, with the operator at the terminal
#   hilrt run configs/robot_hoop.yaml --set backend.twin=true --yes   # the digital twin, prompts answered
name: robot_hoop
description: Hoop task on the real robot (Dynamixel PRO, Kinect v2 tracker, seed §5.4)
seed: 1
generations: 36
task:
  kind: hoop
  hoop: {center: [1.5, 0.0, 1.7], radius: 0.16}
  ball: {radius: 0.13, mass: 0.20}
demonstration:
  path: ../data/demo_throw.csv   # replace with your own: hilrt demo record configs/robot_hoop.yaml --out ...
policy:
  codec: mirrored
# What varies between throws, for `hilrt evaluate --perturb` and training with `--set perturb.train=true`
# (on the twin: the ball's place in the cradles, servo gains, bus latency, contact, camera noise: docs/twin.md;
# real servos model only camera_noise). hil_hoop's amounts.
perturb:
  train: false
  ball_offset: 0.005
  servo_gain: 0.1
  latency: 0.008
  contact: 0.1
  camera_noise: 0.005
optimizer:
  name: cmaes
  sigma0: 1.0
evaluator:
  name: inline
backend:
  name: dynamixel
  # One RS-485 chain per arm; FTDI latency_timer 1 ms (docs/robot.md, bring-up checklist).
  # directions/offsets: the joint calibration (servo = direction * model + offset); check with
  #   hilrt dxl scan --config configs/robot_hoop.yaml --side left   and   hilrt run ... --dry-run
  left: {port: /dev/ttyUSB0, directions: [1, 1, 1, 1, 1, 1], offsets: [0, 0, 0, 0, 0, 0]}
  right: {port: /dev/ttyUSB1, directions: [1, 1, 1, 1, 1, 1], offsets: [0, 0, 0, 0, 0, 0]}
  baud: 3000000                 # the seed's "300000 bps" read as 3 Mbps (not a PRO rate otherwise)
  return_delay: 0
  # Where the arms are parked before a run (left arm, rad; the right mirrored): the cradles open above the
  # stand, every joint away from 0 so the dry run can see a flipped direction. The twin starts here too.
  home: [0.5731, 0.5624, 0.6049, 0.8219, -0.6574, -0.3559]
  home_tolerance: 0.1
  stand: [0.4414, 0.0, 1.3494]  # ball centre on its stand, robot frame, m (checked for reach and collisions)
  pick_retries: 2               # failed picks retried, then the operator decides
  first_throw_speed: 0.5        # a trial swing of the first plan at half speed, without the ball
  prepare_speed: 0.5            # rad/s: the move to the start pose
sensors:
  # The Kinect v2 (docs/vision.md: `hilrt vision calibrate` gives camera_json and its pose in the robot frame).
  # On the twin (backend.twin: true) the twin's rendered Kinect (twin_rgbd) stands in for it.
  camera: {name: kinect_v2}
  tracker:
    name: hsv
runtime:
  on_shutdown: torque_off
