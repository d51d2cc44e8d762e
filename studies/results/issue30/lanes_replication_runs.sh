#!/usr/bin/env bash
# issue 30, fifth session: the replication of the lanes test on fresh packings, seeds 30..59, both
# lanes 1 and lanes 4 (interleave 4, the extrapolation, 2 domains); the rule is in
# docs/results/convergence.md 2c ("The result: not passed, by a hair").  Runs alternate between the
# two settings seed by seed; each finished run is kept and reused, an interrupted one resumes from
# its checkpoint, so the script picks up where it stopped.
WT=${WT:-/work/wt_lanes2}
OUT=${OUT:-/work/study_s5b}
cd "$WT"
export NUMBA_THREADING_LAYER=omp
PY=${PY:-/work/main/.venv/bin/python}
for s in $(seq 30 59); do
    for lanes in 1 4; do
        PYTHONPATH="$WT" $PY studies/convergence_study.py --preset paper --out "$OUT/lanes${lanes}_seed$s" \
            --threads 2 --domains 2 --interleave 4 --acceleration anderson --lanes $lanes --transient-turns 1 \
            --record-turns 0.25 --frames 100 --settings 1e-3,1e-3,$s
    done
done
echo done > "$OUT/DONE"
