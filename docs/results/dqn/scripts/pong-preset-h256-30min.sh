#!/usr/bin/env bash
# Pong, `--dqn-preset small` (its hidden layer 256 wide since the thirteenth session; the runs' config.json are
# the same with or without `--dqn hidden=[256]`) on both cores, ${STEPS:-1200000} steps (≈ 30 min on the machine
# of 2026-12-24), seed ${SEED:-1} (issue 15). Resumable: run again with the same SEED and STEPS.
S=${SEED:-1}
N=${STEPS:-1200000}
exec env LD_LIBRARY_PATH=target/mujoco-3.17.0/lib ${SERL_BENCH:-target/release/serl-bench} train --algo dqn --env pong \
  --steps $N --seed $S --out docs/results/dqn/pong-preset-h256-2t-s$S-$((N / 1000))k --dqn-preset small
