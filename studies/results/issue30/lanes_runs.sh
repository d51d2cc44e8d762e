#!/usr/bin/env bash
# issue 30, fifth session: solver.lanes = 4 (the interleaved sweep four contacts at a time) against
# the interleaved extrapolated runs of docs/results/convergence.md 2c (interleave 4, anderson,
# lanes 1, seeds 0..29); the rule is in that section.  Seeds 0..14 first, then 15..29; each run is
# kept when finished and reused, so the script resumes where it stopped.
cd /work/wt_lanes
export NUMBA_THREADING_LAYER=omp
PY=/work/main/.venv/bin/python
for batch in "0 14" "15 29"; do
    S=""
    for s in $(seq $batch); do S="$S 1e-3,1e-3,$s"; done
    first=${batch% *}
    PYTHONPATH=/work/wt_lanes $PY studies/convergence_study.py --preset paper --out /work/study_s5/lanes4_from$first \
        --threads 2 --domains 2 --interleave 4 --acceleration anderson --lanes 4 --transient-turns 1 \
        --record-turns 0.25 --frames 100 --settings $S
done
echo done > /work/study_s5/DONE
