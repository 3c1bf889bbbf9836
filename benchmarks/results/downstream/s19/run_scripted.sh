#!/bin/bash
# Twentieth session: the scripted-demo comparison rows again, on the code the s19 play rows ran on, so
# that play and scripted demos differ only in their data. As many demos as the s19 play runs' successes
# of the task (N0 of seed 0 plus N1 of seed 1), then the play rows' procedure (rows.sh).
# Usage: run_scripted.sh TASK N0 N1   (pineapple-table-bowl 77 77; bowl-table-shelf 83 83; resumable)
. "$(dirname "$0")/rows.sh"
task=$1; n0=$2; n1=$3
W=runs/downstream/s20
mkdir -p $W/demos
for s in 0 1; do
  d=$W/demos/$task+s$s; num=$([ $s = 0 ] && echo "$n0" || echo "$n1")
  [ -f $d.done ] || { rm -rf $d; $T demos record --task "$task" --num "$num" --seed $s --out $d --json \
      > $d.log 2>&1 && touch $d.done; } || exit 1
done
two_halves "$task" $W "demos$((n0 + n1))-" "demos$((n0 + n1))-s20" --data $W/demos/$task+s0 --data $W/demos/$task+s1
