#!/bin/sh
# Regenerate the figures and tables of docs/results.md from runs/ch5 (see docs/results.md, "How to regenerate").
set -e
RUNS=${1:-runs/ch5}
hilrt report "$RUNS/hoop_cmaes/s1" >/dev/null
hilrt report "$RUNS/hoop_groups_offsets/s1" >/dev/null
for f in fitness delays dmp_trajectories kde_pan; do
  cp "$RUNS/hoop_cmaes/s1/report/$f.png" "docs/figures/sim_hoop_$f.png"
done
cp "$RUNS/hoop_groups_offsets/s1/report/alpha.png" docs/figures/sim_hoop_groups_alpha.png
cp "$RUNS/hoop_groups_offsets/s1/report/arm_variation.png" docs/figures/sim_hoop_groups_arm_variation.png
python tools/bench_learning.py --tables --runs "$RUNS" --write-docs docs/results.md
