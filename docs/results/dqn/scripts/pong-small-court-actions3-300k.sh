#!/usr/bin/env bash
# Pong, `--dqn-preset small` (the court crop) on one thread with 3 actions (`--actions 0,2,3`: NOOP, RIGHT, LEFT,
# without their FIRE twins), 300k steps, seed ${SEED:-1} (issue 15, tenth session, 2026-12-24).
# Resumable: run again with the same --out.
S=${SEED:-1}
exec env LD_LIBRARY_PATH=target/mujoco-3.17.0/lib ${SERL_BENCH:-target/release/serl-bench} train --algo dqn --env pong \
  --steps 300000 --seed $S --out docs/results/dqn/pong-small-court-actions3-s$S-300k --dqn-preset small --actions 0,2,3 \
  --dqn update_threads=1
