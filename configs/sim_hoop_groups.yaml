# The seed's §5.5: the hoop task with GrouPS (seed: first hoop at iteration 18).
#
# GrouPS runs on the seed's 54 mirrored parameters with one group per joint (pan, lift, elbow, wrist-1): measured
# here, seed 1 scores first at generation 6 and every one of 10 seeds scores within 48 generations (median 8.5,
# docs/optimizers.md). The per-arm parameterisation (108 parameters, one group per arm, the seed's figs. 29-30) is
# `--set policy.codec=per_arm`; it does not reach the hoop yet: independent noise on the two arms breaks the
# grip (most rollouts are rejected by the hold check), see docs/optimizers.md "Per-arm codec".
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
  codec: mirrored
  n_basis: 15
  fit: lwr
optimizer:
  name: groups
  groups: joint
evaluator:
  name: process
backend:
  name: pybullet
