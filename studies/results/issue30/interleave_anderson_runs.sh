#!/usr/bin/env bash
# issue 30, third session: interleave 4 with the extrapolation against the straight extrapolated runs
# of docs/results/convergence.md 2c, seeds 0..29 (the rule is in that section); then seed 0 straight
# again, to check that this commit reproduces the committed straight runs.
cd /work/wt_study3
export NUMBA_THREADING_LAYER=omp
PY=/work/main/.venv/bin/python
S=""
for s in $(seq 0 29); do S="$S 1e-3,1e-3,$s"; done
PYTHONPATH=/work/wt_study3 $PY studies/convergence_study.py --preset paper --out /work/study_s3/k4 --threads 2 --domains 2 \
    --interleave 4 --acceleration anderson --transient-turns 1 --record-turns 0.25 --frames 100 --settings $S
PYTHONPATH=/work/wt_study3 $PY studies/convergence_study.py --preset paper --out /work/study_s3/k1_seed0 --threads 2 --domains 2 \
    --interleave 1 --acceleration anderson --transient-turns 1 --record-turns 0.25 --frames 100 --settings 1e-3,1e-3,0
echo done > /work/study_s3/DONE
