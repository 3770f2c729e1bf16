#!/usr/bin/env bash
# Copies finished (and in-progress) run summaries and the π_0 cache into the repo.
D=/work/main/docs/results/lapse/issue13
mkdir -p $D/runs $D/pi0-cache
cd /work/ev/runs
for r in */; do r=${r%/}; t=${r/#lapse-/candidate-}
  case $r in fpt-*|rlgan-*|pad-*|lusr-*) D=/work/main/docs/results/baselines; t=$r;; *) D=/work/main/docs/results/lapse/issue13;; esac
  mkdir -p $D/runs
  if [ ! -f $r/results.json ]; then
    # A run still going: its config and per-seed state (every finished stage's numbers).
    for s in $r/seed-*/state.json; do [ -f $s ] || continue; sd=$(basename $(dirname $s))
      mkdir -p $D/runs/$t/$sd; cp $s $D/runs/$t/$sd/; cp $r/config.toml $D/runs/$t/; done
    continue
  fi
  rm -rf $D/runs/$t/seed-*; mkdir -p $D/runs/$t
  for f in results.json stages.csv config.toml returns.png kappa.png; do [ -f $r/$f ] && cp $r/$f $D/runs/$t/; done
  [ -f $r.time ] && grep -E "Elapsed|Maximum resident" $r.time > $D/runs/$t/time.txt 2>/dev/null
done
D=/work/main/docs/results/lapse/issue13
cd /work/ev/cache
for c in */; do c=${c%/}; [ -f $c/done ] && { mkdir -p $D/pi0-cache/$c; cp $c/* $D/pi0-cache/$c/; }; done
mkdir -p $D/queue; cp /work/ev/jobs-all.txt /work/ev/lanes.log /work/ev/lane2.sh /work/ev/sync.sh $D/queue/ 2>/dev/null
