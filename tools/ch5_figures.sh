#!/bin/sh
# Regenerate the figures and tables of docs/results.md from kept run directories (docs/results.md, "How to
# regenerate"). RUNS: the run root (default runs/ch5); further roots after it are read by the tables too.
set -e
RUNS=${1:-runs/ch5}
ROOTS=""
for r in "$@"; do ROOTS="$ROOTS --runs $r"; done
[ -n "$ROOTS" ] || ROOTS="--runs $RUNS"
fig() {  # fig EXPERIMENT PREFIX FIGURE... : hilrt report of seed 1, its figures copied to docs/figures/PREFIX_*.png
  EXP=$1; PREFIX=$2; shift 2
  RUN=""
  for r in $ROOTS; do [ "$r" = "--runs" ] && continue; [ -d "$r/$EXP/s1" ] && { RUN="$r/$EXP/s1"; break; }; done
  [ -n "$RUN" ] || { echo "no $EXP/s1 under$ROOTS: its figures are left as they are"; return 0; }
  OUT="$RUNS/report_$EXP"  # not inside the run: the run may be another checkout's, read only
  hilrt report "$RUN" --out "$OUT" >/dev/null
  for f in "$@"; do cp "$OUT/$f.png" "docs/figures/${PREFIX}_$f.png"; done
  echo "figures of $RUN -> docs/figures/${PREFIX}_*.png"
}
fig distance_cmaes sim_distance fitness delays dmp_trajectories kde_pan
fig hoop_cmaes sim_hoop fitness delays dmp_trajectories kde_pan
fig hoop_groups_offsets sim_hoop_groups alpha arm_variation
python tools/bench_learning.py --tables $ROOTS --write-docs docs/results.md
