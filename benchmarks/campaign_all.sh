#!/usr/bin/env bash
# The whole learning campaign (docs/RESULTS.md), resumable: run it again after a stop and every run
# goes on from its last checkpoint (campaign.py skips what is already done).
#
#   benchmarks/campaign_all.sh [DIRECTIONS TOP STEP_SIZE NOISE_STD]    # defaults: 16 8 0.02 0.02
#
# 1. piars/UnevenSteppingStones-v0: PI-ARS and end-to-end ARS, seeds 0-2, at least 5,000
#    episodes each;
# 2. piars/QuincuncialPiles-v0: the same, at least 2,000 episodes each.
# A run stops before an iteration that would overrun its episode budget, and an iteration is
# 2 x DIRECTIONS episodes, so each budget is rounded up to whole iterations (with 16
# directions: 5,024 and 2,016 episodes, 157 and 63 iterations).
# Two lanes (one training process per core). CAMPAIGN_ROOT (default runs/campaign) holds the run
# folders and campaign.log. CAMPAIGN_CODE, if set, is a copy of the repository whose src/ and
# benchmarks/ are used instead of this checkout's (its COMMIT file, if any, names the commit),
# so that edits here cannot reach a campaign that runs over several sessions (each resume
# starts new processes that import the code again).
set -euo pipefail
cd "$(dirname "$0")/.."
directions=${1:-16}
top=${2:-8}
step_size=${3:-0.02}
noise_std=${4:-0.02}
root=${CAMPAIGN_ROOT:-runs/campaign}
per_iteration=$((2 * directions))
whole_iterations() { echo $(( ($1 + per_iteration - 1) / per_iteration * per_iteration )); }
code=${CAMPAIGN_CODE:-$PWD}
python=${PYTHON:-.venv/bin/python}
export OPENBLAS_NUM_THREADS=1
export PYTHONPATH="$code/src${PYTHONPATH:+:$PYTHONPATH}"
mkdir -p "$root"
common=(--seeds 0 1 2 --directions "$directions" --top "$top" --step-size "$step_size"
        --noise-std "$noise_std" --lanes 2 --root "$root")
{
  echo "=== $(date -u +%FT%TZ) start: code $code ($(cat "$code/COMMIT" 2>/dev/null \
        || git -C "$code" rev-parse HEAD 2>/dev/null || echo unknown))"
  "$python" "$code/benchmarks/campaign.py" --task UnevenSteppingStones \
      --episodes "$(whole_iterations 5000)" "${common[@]}"
  "$python" "$code/benchmarks/campaign.py" --task QuincuncialPiles \
      --episodes "$(whole_iterations 2000)" "${common[@]}"
  echo "=== $(date -u +%FT%TZ) campaign done"
} >> "$root/campaign.log" 2>&1
