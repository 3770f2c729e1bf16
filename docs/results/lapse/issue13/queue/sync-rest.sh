#!/usr/bin/env bash
# Copies the finished cells of ridge-preset-rest.toml (run in /work/ev/sweep-ridge) and the new pi_0 cache
# entries into the repo.
M=/work/main/docs/results
cd /work/ev/sweep-ridge
for r in */; do r=${r%/}; [ -f $r/results.json ] || continue
  case $r in offline-*) D=$M/baselines/runs;; *) D=$M/lapse/issue13/runs;; esac
  mkdir -p $D/$r
  for f in results.json stages.csv config.toml returns.png kappa.png; do [ -f $r/$f ] && cp $r/$f $D/$r/; done
done
cd /work/ev/cache
for c in */; do c=${c%/}; [ -f $c/done ] && [ ! -d $M/lapse/issue13/pi0-cache/$c ] && { mkdir -p $M/lapse/issue13/pi0-cache/$c; cp $c/* $M/lapse/issue13/pi0-cache/$c/; }; done
# The baselines' seeds 1-2 (docs/results/baselines/queue/sweep-s12.toml, run in /work/ev/sweep-base).
if [ -d /work/ev/sweep-base ]; then
  cd /work/ev/sweep-base
  for r in */; do r=${r%/}; [ -f $r/results.json ] || continue
    mkdir -p $M/baselines/runs/$r
    for f in results.json stages.csv config.toml returns.png; do [ -f $r/$f ] && cp $r/$f $M/baselines/runs/$r/; done
  done
fi
true
