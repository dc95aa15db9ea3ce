#!/usr/bin/env bash
# The robustness finding at the default physics step (1.25 ms), every axis, resumable.
#
#   bash benchmarks/robustness_suite.sh PLANS_DIR [OUT] [JOBS]
#
# PLANS_DIR: convnav experiment --trials 8 --seed 0 --methods m1,m2,m3,m8,m3s --no-extras \
#            --no-figures --out PLANS_DIR (the 2026-12-22 run's plans and trials.csv are kept
#            in benchmarks/robustness_default_step/experiment: pass that folder to resume)
# OUT (benchmarks/robustness_default_step): one folder per axis; the first axis rolls out the
# ideal robot, the others reuse its rows (--ideal). 4 robots besides the nominal, levels
# chosen around the tolerances the 5 ms sweeps found (docs/robustness.md). Each axis prints
# its wall time; a stopped suite resumes where it stopped (run the same command). On a Dask
# cluster add: --executor dask --scheduler tcp://HOST:8786 to ROBUST below.
set -euo pipefail
plans=${1:?usage: robustness_suite.sh PLANS_DIR [OUT] [JOBS]}
out=${2:-benchmarks/robustness_default_step}
jobs=${3:-2}
py=${PYTHON:-.venv/bin/python}
first=tilt_bias_deg
sweep() {  # axis levels [extra flags]
    local axis=$1 levels=$2
    shift 2
    local t0=$SECONDS
    "$py" -m validation robustness --from "$plans" --methods m1,m2,m3,m8,m3s \
        --axis "$axis" --levels "$levels" --particles 4 --jobs "$jobs" \
        --out "$out/$axis" "$@"
    echo "suite: $axis took $((SECONDS - t0)) s"
}
sweep "$first" 0.05,0.2,1
for spec in friction:0.6,0.3 wheel_spread_pct:0.25,1 tilt_noise_deg:0.5,3 heading_walk_deg:1,5 \
            map_relief_m:0.05,0.2 wheel_mismatch_pct:4; do
    sweep "${spec%%:*}" "${spec#*:}" --ideal "$out/$first"
done
