#!/usr/bin/env bash
# Pong, `--dqn-preset small` (the court crop) on one thread with RADIAL-DQN's 4 actions (`--actions 4`: NOOP, FIRE,
# RIGHT, LEFT instead of the minimal set's 6), 300k steps, seed ${SEED:-1} (issue 15, tenth session, 2026-12-24).
# Resumable: run again with the same --out.
S=${SEED:-1}
exec env LD_LIBRARY_PATH=target/mujoco-3.17.0/lib ${SERL_BENCH:-target/release/serl-bench} train --algo dqn --env pong \
  --steps 300000 --seed $S --out docs/results/dqn/pong-small-court-actions4-s$S-300k --dqn-preset small --actions 4 \
  --dqn update_threads=1
