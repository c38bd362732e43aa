# The seed's §5.5: the hoop task with GrouPS (seed: first hoop at iteration 18).
#
# One parameter set per arm (the seed's figs. 29-30) as the `offsets` codec: the mirrored 54 shared by both arms plus
# each arm's offsets from them (162; docs/motion.md), GrouPS's groups by arm and joint (`groups: given`: the shared
# joints, then left.jointK and right.jointK). Results over 10 seeds: docs/results.md §5.5
# (python tools/bench_learning.py --experiment hoop_groups_offsets --seeds 10 --replays 20).
# The mirrored 54 with groups per joint: --set policy.codec=mirrored --set optimizer.groups=joint.
name: sim_hoop_groups
description: Throw the ball into the hoop (simulation, GrouPS, seed §5.5)
seed: 1
generations: 48
task:
  kind: hoop
  hoop: {center: [1.5, 0.0, 1.7], radius: 0.25}
  ball: {radius: 0.13, mass: 0.25}
demonstration:
  path: ../data/demo_throw.csv
policy:
  codec: offsets
  n_basis: 15
  fit: lwr
# The perturbations of configs/sim_hoop.yaml (why: docs/results.md "Perturbations").
perturb:
  train: false
  ball_offset: 0.003
  servo_gain: 0.1
  latency: 0.008
  contact: 0.1
optimizer:
  name: groups
  groups: given
evaluator:
  name: process
backend:
  name: pybullet
