#!/usr/bin/env bash
# Pong, `--dqn-preset small` (its hidden layer 256 wide since the thirteenth session; the runs' config.json are
# the same with or without `--dqn hidden=[256]`) on both cores, ${STEPS:-1200000} steps (≈ 30 min on the machine
# of 2026-12-24), seed ${SEED:-1} (issue 15), with any further `train` arguments given after NAME, e.g. the
# fourteenth session's Munchausen run:
#   NAME=munchausen SEED=1 ./pong-preset-h256-30min.sh --dqn 'munchausen={}' --dqn double=false
# Since the fourteenth session the preset decays Adam's rate on to 1e-6 (the runs `pong-preset-h256-final1e-6-*`);
# add `--dqn learning_rate_final=null` to rerun the thirteenth session's `pong-preset-h256-*` runs.
# Resumable: run again with the same NAME, SEED, STEPS and arguments.
S=${SEED:-1}
N=${STEPS:-1200000}
exec env LD_LIBRARY_PATH=target/mujoco-3.17.0/lib ${SERL_BENCH:-target/release/serl-bench} train --algo dqn --env pong \
  --steps $N --seed $S --out docs/results/dqn/pong-preset-${NAME:-h256}-2t-s$S-$((N / 1000))k --dqn-preset small "$@"
