# Sourced by this folder's run*.sh: the procedure every DP row here follows, resumable (each step skips
# what is done). 30000 steps (seed 0, flatten head, one torch thread), eval seeds 0-4 x 20 trials; then
# 30000 more warm-started from it (--init, --seed 1), eval seeds 0-4. Training and evaluation run on
# the code that recorded the play data (worktree /work/wt/s19 = 9cd7b50).
# Usage: two_halves TASK WORK STEM NAME DATA...  checkpoints WORK/STEM{30k,60k}/TASK, logs
#        WORK/logs/TASK-dp-NAME-{30k,warm60k}-seedS.json; DATA are `tether learn train` --data arguments.
cd /work/main || exit 1
export MUJOCO_GL=egl PYTHONPATH=/work/wt/s19/src
T=/work/main/.venv/bin/tether

two_halves() {
  local task=$1 work=$2 stem=$3 name=$4 s half ckpt log init
  shift 4
  mkdir -p "$work/logs"
  for half in 30k 60k; do
    ckpt=$work/${stem}$half/$task
    init=(); [ $half = 60k ] && init=(--seed 1 --init "$work/${stem}30k/$task")
    grep -q '"done": true' "$ckpt/progress.json" 2>/dev/null || $T learn train "$@" --task "$task" \
        --out "$ckpt" --steps 30000 --head flatten --threads 1 "${init[@]}" --json || return 1
    for s in 0 1 2 3 4; do
      log=$work/logs/$task-dp-$name-$([ $half = 30k ] && echo 30k || echo warm60k)-seed$s.json
      [ -f "$log" ] || $T learn eval --ckpt "$ckpt" --task "$task" --trials 20 --seed $s --log "$log" \
          --json || return 1
    done
  done
  echo "done $task $name"
}
