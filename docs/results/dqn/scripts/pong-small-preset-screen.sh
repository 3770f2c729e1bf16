#!/usr/bin/env bash
# Pong, `--dqn-preset small` as of the tenth session on ONE thread (update_threads=1), ${STEPS:-1100000} steps,
# seed ${SEED:-1}, with one change given as NAME and `--dqn` settings (issue 15, eleventh session, 2026-12-24):
#   NAME=decay490k ./pong-small-preset-screen.sh learning_rate_decay_steps=490000
#   NAME=b16 ./pong-small-preset-screen.sh batch_size=16
# Two of them run side by side, one core each. Resumable: run again with the same NAME and settings.
# The preset changed after these screens (batch 16, the decay over 490k steps); the first two settings below
# restore the tenth session's, which the screens ran with.
S=${SEED:-1}
N=${STEPS:-1100000}
sets=()
for kv in "$@"; do sets+=(--dqn "$kv"); done
exec env LD_LIBRARY_PATH=target/mujoco-3.17.0/lib ${SERL_BENCH:-target/release/serl-bench} train --algo dqn --env pong \
  --steps $N --seed $S --out docs/results/dqn/pong-small-preset-$NAME-s$S-$((N / 1000))k --dqn-preset small \
  --dqn update_threads=1 --dqn batch_size=32 --dqn learning_rate_decay_steps=null "${sets[@]}"
