# The digital twin learns the hoop (docs/twin.md): the robot's software path byte for byte — dynamixel backend,
# driver (pyserial-asyncio), two pseudo-terminals, the servo emulator in physics mode whose 12 servos are the
# joints of the PyBullet robot, stepped on the wall clock — and the reward from a rendered Kinect-like RGB-D
# camera through the capture task, the HSV tracker and the trail code. Each rollout: ball back on its stand,
# the pick, the move to the start pose, the throw at 250 Hz, the flight watched by the camera (~12-15 s of wall
# time on a 2-core host). Start it from a finished simulation run: `hilrt run configs/hil_hoop.yaml
# --init-from runs/sim_hoop_robot-…` (the run's final mean and step size; configs/sim_hoop_robot.yaml trains with
# the robot's servo law and missed deadlines, docs/results.md §5.4); watch it with `hilrt monitor`.
name: hil_hoop
description: Hoop task on the digital twin (dynamixel driver on ptys, physics-mode emulator, rendered camera)
seed: 1
generations: 3
stop:
  success_streak: 1        # a hoop through the camera ends the run
task:
  kind: hoop
  hoop: {center: [1.5, 0.0, 1.7], radius: 0.25}
  ball: {radius: 0.13, mass: 0.25}
demonstration:
  path: ../data/demo_throw.csv
policy:
  codec: mirrored
# What varies between real throws, for `hilrt evaluate --perturb` (and training with `train: true`): sim_hoop's
# amounts (docs/results.md "Perturbations") plus 5 mm of camera noise; what each does on the twin: docs/twin.md.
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
  popsize: 6               # sequential wall-clock rollouts: a small population
evaluator:
  name: inline             # one robot: rollouts one after another
backend:
  name: dynamixel
  twin: true               # both buses are the physics-mode emulator (its own process)
  baud: 3000000
  timeout: 0.2             # the emulator is a Python process on a shared host (10 ms is the robot's default):
  retries: 2               # under load 10-20 here, 50 ms was not always enough
  assume_yes: true         # the twin's operator prompts (docs/robot.md) answered: its pick is automatic
sensors:
  camera: {name: twin_rgbd, eye: [0.75, -3.0, 1.5], target: [0.75, 0.0, 1.5], color_scale: 0.15, depth_scale: 0.3}
  tracker: {name: hsv}
runtime:
  on_shutdown: hold
  watchdog_missed_deadlines: 100   # a shared 2-core host stalls for tens of ms (the robot's PC would not)
  barrier_timeout: 1.0
  # An arm reaches a waypoint on the first tick after its nominal end, and arrives once its sync read has
  # come back (≈ 1-3 ms from the Python emulator here, ≈ 1 ms on the robot): with the default 1.5 periods most
  # waypoints released late and the throw ran ≈ 20 % slow (docs/twin.md). 6 periods keep it on its timing.
  barrier_slack: 6
