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
  # Rejected plans are drawn again (configs/sim_hoop.yaml; docs/learning.md "Redrawing rejected plans").
  redraw_rejected: 30
# The stop rule, perturbations and robust training of configs/sim_hoop.yaml (why: docs/results.md "Perturbations";
# on GrouPS: docs/results.md §5.5, 20 seeds 364/400 perturbed replays against 321/400 without the three options).
# Without them (the settings before): --set perturb.worlds=1 --set on_learned.after=mean_hit --set stop.robust.streak=1
stop:
  robust: {replays: 20, hits: 19, streak: 2}
perturb:
  train: after_learned
  common: true
  worlds: 3
  ball_offset: 0.003
  servo_gain: 0.1
  latency: 0.008
  contact: 0.1
# GrouPS's exploration does not shrink (std ≈ 1.2·scale, docs/optimizers.md): scale 0.8 explores about as far as
# CMA-ES's σ over a hoop run (0.7-0.95); the first batch samples at that std too (init_tau = the settled
# E[τ]/c = 1/1.5, W entries 0.3), not at the port's 5.6 that gave a whole first generation of rejected plans.
optimizer:
  name: groups
  groups: given
  scale: 0.8
  init_tau: 0.667
  init_w_std: 0.3
  # Once a mean hits and passes its first perturbed checks (on_learned), the exploration × 0.3 (as sim_hoop's
  # sigma_on_learned; docs/optimizers.md).
  scale_on_learned: 0.3
on_learned:
  after: robust_checks
  check_hits: 4
evaluator:
  name: process
backend:
  name: pybullet
