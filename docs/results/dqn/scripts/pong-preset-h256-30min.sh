#!/usr/bin/env bash
# Pong, `--dqn-preset small` with a 256-wide hidden layer (`--dqn hidden=[256]`, the preset since the thirteenth
# session) on both cores, ${STEPS:-1200000} steps (≈ 30 min on the machine of 2026-12-24), seed ${SEED:-1}
# (issue 15). Resumable: run again with the same SEED and STEPS.
S=${SEED:-1}
N=${STEPS:-1200000}
exec env LD_LIBRARY_PATH=target/mujoco-3.17.0/lib ${SERL_BENCH:-target/release/serl-bench} train --algo dqn --env pong \
  --steps $N --seed $S --out docs/results/dqn/pong-preset-h256-2t-s$S-$((N / 1000))k --dqn-preset small \
  --dqn 'hidden=[256]'
