#!/bin/bash
# Twenty-first session: DP on the 10 scripted demos per task that seeded the s19 play runs (recorded by
# play seed 1 under its out/demos, the demos Tether warps), with the budget and procedure of every
# other row here (rows.sh). Issue 11's "DP on 10 demos clearly below" row, at the headline rows' budget
# and code (before, only a 12000-step row on older code existed).
# Usage: run_demos10.sh TASK   (resumable)
. "$(dirname "$0")/rows.sh"
two_halves "$1" runs/downstream/s21 demos10- demos10-s21 --data runs/bench/s19/play_spread_s1/demos
