#!/usr/bin/env bash
# Pong, `--dqn-preset small` on the court alone (`--crop 34,0,160,160`) with the update on both cores
# (`--dqn update_threads=2`: the minibatch in two shards of 16), 600k steps, seed ${SEED:-1} (issue 15, ninth
# session, 2026-12-22): the 30-minute budget on this machine's two cores. Resumable: run again with the same --out.
S=${SEED:-1}
exec env LD_LIBRARY_PATH=target/mujoco-3.17.0/lib ${SERL_BENCH:-target/release/serl-bench} train --algo dqn --env pong \
  --steps 600000 --seed $S --out docs/results/dqn/pong-small-court-2t-s$S-600k --dqn-preset small --crop 34,0,160,160 \
  --dqn update_threads=2
