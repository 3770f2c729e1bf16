#!/usr/bin/env bash
# Copies the finished runs of the given sweep folders (default: /work/ev/sweep) into
# docs/results/baselines/runs/: results, stages, config and plot of each finished run; of a run
# still going, its config and per-seed state.
#   docs/results/baselines/queue/sync-sweep.sh /work/ev/sweep-cup /work/ev/sweep-base
set -euo pipefail
D=$(cd "$(dirname "$0")/.." && pwd)
mkdir -p "$D/runs"
for sweep in "${@:-/work/ev/sweep}"; do
  cd "$sweep"
  for r in */; do r=${r%/}; [ "$r" = logs ] && continue
    if [ ! -f "$r/results.json" ]; then
      for s in "$r"/seed-*/state.json; do [ -f "$s" ] || continue; sd=$(basename "$(dirname "$s")")
        mkdir -p "$D/runs/$r/$sd"; cp "$s" "$D/runs/$r/$sd/"; cp "$r/config.toml" "$D/runs/$r/"; done
      continue
    fi
    rm -rf "$D/runs/$r"/seed-*; mkdir -p "$D/runs/$r"
    for f in results.json stages.csv config.toml returns.png; do
      if [ -f "$r/$f" ]; then cp "$r/$f" "$D/runs/$r/"; fi
    done
  done
done
