#!/usr/bin/env bash
# Wall seconds of a 20k-step Pong DQN run learning from step 1,000 (one evaluation episode at the end), for
# interleaved A/B timings such as the thirteenth session's (docs/performance.md: the 256-wide hidden layer against
# 128, and `forward_tape_again`; 4 runs each, A B B A ...):
#   for v in 128 256 256 128; do ./time-20k.sh /tmp/t$v --dqn-preset small --dqn "hidden=[$v]"; done
# OUT is deleted first. Run from the repository's root; SERL_BENCH= picks the binary.
set -euo pipefail
OUT=$1
shift
rm -rf "$OUT"
LD_LIBRARY_PATH=target/mujoco-3.17.0/lib ${SERL_BENCH:-target/release/serl-bench} train --algo dqn --env pong \
  --steps 20000 --seed 1 --out "$OUT" --dqn learning_starts=1000 --eval-episodes 1 "$@" >/dev/null 2>&1
python3 -c "import json, sys; print(json.load(open(sys.argv[1]))['wall_s'], *sys.argv[2:])" "$OUT/summary.json" "$@"
