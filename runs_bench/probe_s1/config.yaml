name: sim_hoop
description: Throw the ball into the hoop (simulation, CMA-ES, seed ch. 5.3)
seed: 1
generations: 48
max_rollouts: null
stop:
  success_streak: null
  target_cost: null
  mean_success_streak: null
robot:
  name: basketbot
  shoulder_height: 1.6
  arm_spacing: 0.5
  base_height: null
  throwing_joints:
  - joint2
  - joint3
  - joint4
  fixed_pose:
  - 0.0
  - 0.0
  - 0.0
  - 0.0
  - -0.6
  - 0.0
  hold_tolerance: 0.012
task:
  kind: hoop
  hoop:
    center:
    - 1.5
    - 0.0
    - 1.7
    radius: 0.25
    rim_thickness: 0.01
    backboard: false
  ball:
    radius: 0.13
    mass: 0.25
  reward: null
  success_margin: 0.03
  held_samples: ignore
  no_release_penalty: 1.0
demonstration:
  path: /work/wt/results/data/demo_throw.csv
  units: rad
policy:
  codec: mirrored
  n_basis: 15
  fit: lwr
  ridge: 1.0e-08
  duration: null
  waypoint_step: 0.06
  waypoint_dt: 0.019
  waypoint_timing: throw
  scales: {}
  invalid_penalty: 10.0
runtime:
  rate_hz: 250.0
  barrier_timeout: 0.25
  goal_tolerance: 0.05
  path_tolerance: 0.5
  waypoint_tolerance: null
  goal_time_tolerance: 0.5
  watchdog_stale_reads: 5
  watchdog_missed_deadlines: 25
  watchdog_disable_after: 0.1
  on_shutdown: hold
  on_estop: hold
  timing: auto
  spin_margin: 0.0002
optimizer:
  name: cmaes
  sigma0: 1.0
evaluator:
  name: process
backend:
  name: pybullet
mean_rollout: true
failures:
  retries: 1
  max_in_a_row: 5
  stop_on:
  - estop
  - hardware_error
perturb:
  train: false
  ball_offset: 0.0
  servo_gain: 0.0
  latency: 0.0
  contact: 0.0
  camera_noise: 0.0
sensors:
  camera: null
  tracker: null
bus:
  enabled: false
  mode: peer
  listen:
  - tcp/127.0.0.1:7447
  connect: []
  multicast_scouting: false
  namespace: null
  joint_state_decimation: 10
  certs: null
  tls_listen:
  - tls/127.0.0.1:7448
  connect_timeout: 5.0
output:
  dir: runs
  keep_joint_trajectories: false
  video: false
