#!/bin/bash
# Twenty-third session: a second training run of the two pineapple-table-bowl 60000-step rows whose gap
# misses issue 11's 0.05 margin (play 401/500, scripted demos 436/500 in ../s19/trials/), to measure how
# much one training run moves a row. Same code (worktree /work/wt/s19 = 9cd7b50), budget and procedure
# as ../s19/rows.sh (30000 steps, then 30000 more warm-started with --init), but training seeds 10 and
# 11 instead of 0 and 1, and every half evaluated on eval seeds 0-24 x 20 trials (the same 500 scenes).
# The checkpoints of the first runs were lost with runs/, so the data is made again:
#   play:     tether sim rerender of the committed trajectories of the 154 play successes
#             (../../play_s19/trajectories/, main's rerender; light and sensor noise drawn again)
#   scripted: tether demos record, 77 demos with seed 0 plus 77 with seed 1, as ../s19/run_scripted.sh
# Usage: replicate.sh play|scripted   (resumable: every step skips what is done)
cd /work/main || exit 1
export MUJOCO_GL=egl
T=/work/main/.venv/bin/tether
task=pineapple-table-bowl; row=$1
W=runs/downstream/s23
mkdir -p $W/logs $W/data
data=()
case $row in
  play)
    for s in 1 2; do
      d=$W/data/play-s$s
      [ -f $d.done ] || { $T sim rerender benchmarks/results/play_s19/trajectories/spread_s$s.npz \
          --task $task --out $d --json > $d.log 2>&1 && touch $d.done; } || exit 1
      data+=(--data $d)
    done ;;
  scripted)
    for s in 0 1; do
      d=$W/data/scripted-s$s
      [ -f $d.done ] || { rm -rf $d; PYTHONPATH=/work/wt/s19/src $T demos record --task $task --num 77 \
          --seed $s --out $d --json > $d.log 2>&1 && touch $d.done; } || exit 1
      data+=(--data $d)
    done ;;
  *) echo "usage: replicate.sh play|scripted" >&2; exit 2 ;;
esac
export PYTHONPATH=/work/wt/s19/src
for half in 30k 60k; do
  ckpt=$W/$row-$half
  if [ $half = 30k ]; then init=(--seed 10); else init=(--seed 11 --init $W/$row-30k); fi
  grep -q '"done": true' "$ckpt/progress.json" 2>/dev/null || $T learn train "${data[@]}" --task $task \
      --out "$ckpt" --steps 30000 --head flatten --threads 1 "${init[@]}" --json > "$ckpt.train.log" 2>&1 \
      || exit 1
done
for half in 60k 30k; do
  for s in $(seq 0 24); do
    log=$W/logs/$task-dp-$row-r2-$half-seed$s.json
    [ -f "$log" ] || $T learn eval --ckpt $W/$row-$half --task $task --trials 20 --seed $s --log "$log" \
        --json > /dev/null || exit 1
  done
done
echo "done $row"
