#!/usr/bin/env bash
# Agent steps/s of a Pong DQN training run between its 20th and 80th second, read from the run's metrics.csv
# (a row every 1,000 steps). The twelfth session's speed windows (docs/games/README.md), e.g.
#   ./steps-per-second.sh /tmp/ab4 --dqn-preset small --stack 4 --dqn learning_starts=1000
#   ./steps-per-second.sh /tmp/ab2 --dqn-preset small --stack 2 --dqn learning_starts=1000
# A run's own summary.json includes its final evaluation, which dominates a short run; this window does not.
# OUT is deleted first. Run from the repository's root; SERL_BENCH= picks the binary.
set -euo pipefail
OUT=$1
shift
rm -rf "$OUT"
LD_LIBRARY_PATH=target/mujoco-3.17.0/lib ${SERL_BENCH:-target/release/serl-bench} train --algo dqn --env pong \
  --steps 500000 --seed 1 --out "$OUT" "$@" >/dev/null 2>&1 &
pid=$!
last() { tail -1 "$OUT/metrics.csv" | cut -d, -f1; }
sleep 20
a=$(last)
sleep 60
b=$(last)
kill "$pid"
wait "$pid" 2>/dev/null || true
echo "$(((b - a) / 60)) steps/s ($a -> $b) $*"
