#!/usr/bin/env bash
# Generalisation over U (rows GENU and AT): every method's cost above optimization at U = 20, 35, 50, 65, 80 on the
# same 10 episodes of seed 40000 (the episodes do not depend on M). Needs runs/exp/GENU_s0-2 (queue_25.txt),
# runs/exp/AT{35,65,80}_s0 (queue_26.txt), the suite's paper and u20 runs (s0–s2, s0–s1) and runs/exp/churnU/U20, U35
# (optimization and the former default's u20 job at U = 20 and 35). Step "opt" is the slow one (about 30 s a
# episode of optimization); "eval" the runs; "table" prints the paired tables.
#   bash experiments/generalisation_u.sh opt eval table
set -eu
cd "$(dirname "$0")/.."
g=runs/exp/genU
ev() { python evaluate.py "$@" --episodes 10 --seeds 40000; }
for step in "$@"; do
  case $step in
    opt)
      for U in 50 65 80; do
        ev --baselines optimization fairness_all --set scenario.num_mus=$U --set scenario.max_mus_per_uav=27 --out $g/base_U$U
      done ;;
    eval)
      for U in 20 35 50 65 80; do
        ev genu=runs/exp/GENU_s0,runs/exp/GENU_s1,runs/exp/GENU_s2 --baselines --set scenario.num_mus=$U --out $g/genu_U$U
      done
      P=default_50=runs/suite_paper/paper__s0,runs/suite_paper/paper__s1,runs/suite_paper/paper__s2
      ev $P --baselines --out $g/default_U50
      for U in 20 35; do ev $P --baselines --set scenario.num_mus=$U --out $g/default_U$U; done
      for U in 35 65 80; do ev at$U=runs/exp/AT${U}_s0 --baselines --out $g/at_U$U; done
      ev u20_cruise=runs/suite_paper/u20__s0,runs/suite_paper/u20__s1 --baselines --out $g/at_U20 ;;
    table)
      python experiments/paired.py $g/genu_U20 $g/default_U20 $g/at_U20 runs/exp/churnU/U20 --markdown
      python experiments/paired.py $g/genu_U35 $g/default_U35 $g/at_U35 runs/exp/churnU/U35 --markdown
      python experiments/paired.py $g/genu_U50 $g/default_U50 $g/base_U50 --markdown
      python experiments/paired.py $g/genu_U65 $g/at_U65 $g/base_U65 --markdown
      python experiments/paired.py $g/genu_U80 $g/at_U80 $g/base_U80 --markdown ;;
    *) echo "unknown step $step (opt, eval, table)" >&2; exit 2 ;;
  esac
done
