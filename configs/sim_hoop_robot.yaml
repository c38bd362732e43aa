# The sim run whose policy goes to the robot (configs/hil_hoop.yaml on the twin, configs/robot_hoop.yaml):
# configs/sim_hoop.yaml with the robot's servo law and its missed deadlines (docs/results.md §5.4 "Training for
# the robot"). Its ten deployed means hit 83/100 twin rollouts through the camera against 69/100 for
# sim_hoop.yaml's on the idle machine (python tools/bench_learning.py --experiment hoop_cmaes_p_servo_missed --seeds
# 10 --replays 20, then hilrt evaluate configs/hil_hoop.yaml --run RUN --repeats 10); the missed ticks alone gave
# 77/100, the P servo alone 57/100. The two changes from sim_hoop.yaml:
# - backend.servo_feedforward: none — a Dynamixel PRO in position mode is told Goal Positions only (a position P
#   loop over its velocity PI loop, shared/specs/dynamixel-pro.md), not the command's velocity.
# - perturb.missed_ticks: 0.1 — in the perturbed rollouts (training after the mean hits, the robust checks, the
#   replays) each arm's command misses its tick with probability 0.1, the rate of missed deadlines the twin's loop
#   shows on 2 cores (docs/results.md §5.4 "Missed deadlines").
# The task stays the simulation's (hoop radius 0.25 m, ball 0.25 kg), also for robot_hoop.yaml's 0.16 m / 0.20 kg:
# these means hit the robot's hoop on the twin 53/100, those trained on it 32/100 (docs/results.md §5.4 "The
# robot's task"), so --init-from's warning that the source learned another task is expected there.
# Run: hilrt run configs/sim_hoop_robot.yaml; then hilrt run configs/hil_hoop.yaml --init-from runs/sim_hoop_robot-…
name: sim_hoop_robot
description: "Throw the ball into the hoop (simulation for the robot: its servo law and missed deadlines)"
seed: 1
generations: 48
# The run ends once its mean (the deployed policy) hits nominally AND in 19 of 20 perturbed replays (never told to
# the optimiser; docs/learning.md "Robust stop") in two generations in a row; it keeps the second as its policy. After the first generation whose
# mean hits (learned), the samples are perturbed: each is told its mean cost over 3 worlds shared by the
# generation's samples, so CMA-ES moves the mean towards throws that hit whatever the ball's place and the contact.
# Why: docs/results.md "Perturbations" and "What was tried for the last seeds".
# The seed's 48 iterations without the stop rule: --set stop.robust=null --set on_learned.after=mean_hit (and
# --set perturb.train=false: nominal).
stop:
  success_streak: null
  # streak 2: two means in a row must pass, and the second is deployed (a mean picked for 19 of 20 checks hits
  # ≈ 91 % of fresh replays, one whose predecessor passed too ≈ 95 %: docs/results.md).
  robust: {replays: 20, hits: 19, streak: 2}
task:
  kind: hoop
  hoop: {center: [1.5, 0.0, 1.7], radius: 0.25}
  ball: {radius: 0.13, mass: 0.25}
demonstration:
  path: ../data/demo_throw.csv
policy:
  codec: mirrored
  n_basis: 15
  fit: lwr
  # A sample whose plan the validation rejects (it never moves the arms) is drawn again, up to 30 times, so every
  # sample told is a throw (docs/learning.md "Redrawing rejected plans"; measured: docs/results.md).
  redraw_rejected: 30
# What varies between real throws (docs/learning.md "Perturbations"; the amounts and why: docs/results.md
# "Perturbations"): used by `hilrt evaluate --perturb`, stop.robust's replays, and the training samples (train).
perturb:
  train: after_learned
  common: true
  worlds: 3
  ball_offset: 0.003
  servo_gain: 0.1
  latency: 0.008
  contact: 0.1
  missed_ticks: 0.1
optimizer:
  name: cmaes
  sigma0: 1.0
  # Once a mean hits and passes its first perturbed checks (on_learned below), σ × 0.3: the samples then search
  # around a mean that hits instead of jumping across the region that hits (docs/optimizers.md; measured:
  # docs/results.md). The seed's plain CMA-ES: --set optimizer.sigma_on_learned=null --set
  # policy.redraw_rejected=0 --set perturb.worlds=1 --set on_learned.after=mean_hit.
  sigma_on_learned: 0.3
# The optimiser narrows its search (sigma_on_learned) at the first mean that hits nominally and in 4 of its first 5
# perturbed checks, not at the first nominal hit (docs/learning.md "Once the mean hits").
on_learned:
  after: robust_checks
  check_hits: 4
evaluator:
  name: process
backend:
  name: pybullet
  servo_feedforward: none
bus:
  enabled: true
output:
  dir: runs
