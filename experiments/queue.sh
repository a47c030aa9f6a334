#!/usr/bin/env bash
# Run the training jobs of a queue file, two at a time (the machine has 2 cores).
# Each line: NAME SEED [--set KEY=VALUE ...]; output in runs/exp/NAME_sSEED (skipped when that folder exists:
# finished, or running under another queue; delete it to rerun).
# A line starting with "base " runs the code of the worktree $BASE_WORKTREE (a fixed earlier commit, named in the
# experiment log beside the rows that use it). JOBS=1 runs one job at a time; WORKERS=2 gives a job's PPO
# updates two threads (the results do not depend on it).
#   bash experiments/queue.sh experiments/queue_1.txt
set -u
cd "$(dirname "$0")/.."
queue=$1
run_one() {
  line="$1"
  set -- $line
  root=.
  workers="--workers ${WORKERS:-1}"  # the PPO updates' threads: 1 per job when two jobs share the 2 cores
  if [ "$1" = "base" ]; then root=${BASE_WORKTREE:?set BASE_WORKTREE to a worktree of the base commit}; workers=""; shift; fi
  name=$1; seed=$2; shift 2
  dir=$PWD/runs/exp/${name}_s${seed}
  [ -e "$dir" ] && exit 0
  (cd "$root" && python train.py --seed "$seed" --run-dir "$dir" --no-progress $workers "$@") > "$dir.log" 2>&1
}
export -f run_one
grep -v '^#' "$queue" | grep -v '^$' | xargs -P "${JOBS:-2}" -I{} bash -c 'run_one "{}"'
