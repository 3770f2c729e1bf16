#!/usr/bin/env bash
# Copies the seed-0 Table 1 sweep's run summaries (finished: results, stages, config, plots; running:
# config and per-seed state) into docs/results/baselines/runs/, with the spec and the sweep log.
D=/work/main/docs/results/baselines
mkdir -p $D/runs $D/queue
cd /work/ev/sweep
for r in */; do r=${r%/}; [ "$r" = logs ] && continue
  if [ ! -f $r/results.json ]; then
    for s in $r/seed-*/state.json; do [ -f $s ] || continue; sd=$(basename $(dirname $s))
      mkdir -p $D/runs/$r/$sd; cp $s $D/runs/$r/$sd/; cp $r/config.toml $D/runs/$r/; done
    continue
  fi
  rm -rf $D/runs/$r/seed-*; mkdir -p $D/runs/$r
  for f in results.json stages.csv config.toml returns.png; do [ -f $r/$f ] && cp $r/$f $D/runs/$r/; done
done
cp /work/ev/sweep-s0.toml /work/ev/sync-sweep.sh $D/queue/
grep -v MuJoCo /work/ev/sweep-s0b.log > $D/queue/sweep-s0.log 2>/dev/null
