#!/bin/sh
# Copies the summaries of finished protocol runs (not checkpoints or datasets) into docs/results/lapse/:
#   [DEST=docs/results/lapse] tools/collect_results.sh runs/v3/lapse-hopper runs/v3/offline-hopper ...
set -e
for run in "$@"; do
  [ -f "$run/results.json" ] || { echo "skip $run (not finished)"; continue; }
  dst="${DEST:-docs/results/lapse}/$(basename "$run")"
  mkdir -p "$dst"
  for f in config.toml results.json stages.csv returns.png kappa.png; do
    [ -f "$run/$f" ] && cp "$run/$f" "$dst/"
  done
  for s in "$run"/seed-*; do
    [ -f "$s/pi0-metrics.csv" ] && cp "$s/pi0-metrics.csv" "$dst/$(basename "$s")-pi0-metrics.csv"
  done
  echo "$dst"
done
