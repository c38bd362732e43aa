# The seed's §5.5: the hoop task with GrouPS (one parameter set per arm, one group per arm).
name: sim_hoop_groups
description: Throw the ball into the hoop (simulation, GrouPS, seed ch. 5.5)
seed: 1
generations: 48
task:
  kind: hoop
  hoop: {center: [1.5, 0.0, 1.7], radius: 0.25}
  ball: {radius: 0.13, mass: 0.25}
demonstration:
  path: ../data/demo_throw.csv
policy:
  codec: per_arm
  n_basis: 15
  fit: lwr
optimizer:
  name: groups
evaluator:
  name: process
backend:
  name: pybullet
