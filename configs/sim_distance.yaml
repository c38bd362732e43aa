# The seed's §5.3.1: throw as far as possible in simulation, CMA-ES with σ0 = 0.85 for 130 iterations.
name: sim_distance
description: Maximise the throw distance (simulation, CMA-ES, seed §5.3.1)
seed: 1
generations: 130
task:
  kind: distance
  ball: {radius: 0.13, mass: 0.25}
demonstration:
  path: ../data/demo_throw.csv
policy:
  codec: mirrored
  n_basis: 15
  fit: lwr
optimizer:
  name: cmaes
  sigma0: 0.85
evaluator:
  name: process
backend:
  name: pybullet
