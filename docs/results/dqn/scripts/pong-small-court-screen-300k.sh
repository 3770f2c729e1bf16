#!/usr/bin/env bash
# Pong, `--dqn-preset small` (the court crop) on one thread, 300k steps, seed ${SEED:-1}, with one change from
# `pong-small-court-300k.sh` given as NAME and `--dqn` settings (issue 15, tenth session, 2026-12-24), e.g.
#   NAME=b64-tf2 ./pong-small-court-screen-300k.sh batch_size=64 train_freq=2
#   NAME=lr-end1e-5 ./pong-small-court-screen-300k.sh learning_rate_end=1e-5
# Two of them run side by side, one core each. Resumable: run again with the same NAME and settings.
S=${SEED:-1}
sets=()
for kv in "$@"; do sets+=(--dqn "$kv"); done
exec env LD_LIBRARY_PATH=target/mujoco-3.17.0/lib ${SERL_BENCH:-target/release/serl-bench} train --algo dqn --env pong \
  --steps 300000 --seed $S --out docs/results/dqn/pong-small-court-$NAME-s$S-300k --dqn-preset small \
  --dqn update_threads=1 "${sets[@]}"
