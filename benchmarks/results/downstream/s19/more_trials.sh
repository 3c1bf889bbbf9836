#!/bin/bash
# Twenty-second session: 400 more trials (eval seeds 5-24 x 20) for each 60000-step DP row, so that
# play's 0.05 margin to scripted demos is judged on 500 trials a row instead of 100 (the 100-trial
# interval of a difference is about +-0.09, wider than the margin). Declared before any of these trials
# ran: the verdict is taken on all 500, whatever they say. Same checkpoints, code (worktree
# /work/wt/s19) and evaluation as rows.sh; logs beside the first 100.
# Usage: more_trials.sh TASK ROW...  (ROW: play, scripted, demos10; resumable)
cd /work/main || exit 1
export MUJOCO_GL=egl PYTHONPATH=/work/wt/s19/src
T=/work/main/.venv/bin/tether
task=$1; shift
n=$([ "$task" = pineapple-table-bowl ] && echo 154 || echo 166)
for which in "$@"; do
  case $which in
    play) work=runs/downstream/s19 ckpt=spread60k name=spread ;;
    scripted) work=runs/downstream/s20 ckpt=demos$n-60k name=demos$n-s20 ;;
    demos10) work=runs/downstream/s21 ckpt=demos10-60k name=demos10-s21 ;;
    *) echo "unknown row $which"; exit 1 ;;
  esac
  for s in $(seq 5 24); do
    log=$work/logs/$task-dp-$name-warm60k-seed$s.json
    [ -f "$log" ] || $T learn eval --ckpt "$work/$ckpt/$task" --task "$task" --trials 20 --seed "$s" \
        --log "$log" --json || exit 1
  done
  echo "done $task $which"
done
