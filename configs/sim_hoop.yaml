# The seed's §5.3.2: throw the ball into a hoop in simulation, CMA-ES with σ0 = 1.0 for 48 iterations.
# Run: hilrt run configs/sim_hoop.yaml        Check: hilrt validate configs/sim_hoop.yaml
name: sim_hoop
description: Throw the ball into the hoop (simulation, CMA-ES, seed §5.3.2)
seed: 1
generations: 48
stop:
  success_streak: null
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
# What varies between real throws (docs/learning.md "Perturbations"; the amounts and why: docs/results.md
# "Perturbations"): used by `hilrt evaluate --perturb`, and by training when `train: true`.
perturb:
  train: false
  ball_offset: 0.003
  servo_gain: 0.1
  latency: 0.008
  contact: 0.1
optimizer:
  name: cmaes
  sigma0: 1.0
evaluator:
  name: process
backend:
  name: pybullet
bus:
  enabled: true
output:
  dir: runs
