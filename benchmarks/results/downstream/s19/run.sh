#!/bin/bash
# Nineteenth session: Diffusion Policy on the spread-drop-off play runs of ../../play_s19/ (seeds 1 and 2,
# 1000 attempts, dense matcher, vision stack, nothing privileged), with the budget and procedure of
# every earlier row (../spread/run.sh, ../longer/run_warm.sh), now in rows.sh.
# Usage: run.sh TASK   (waits for the play runs; resumable)
B=/work/main/runs/bench/s19
until grep -q "play done" $B/play.log 2>/dev/null; do sleep 60; done
. "$(dirname "$0")/rows.sh"
two_halves "$1" runs/downstream/s19 spread spread --data $B/play_spread_s1/play --data $B/play_spread_s2/play
