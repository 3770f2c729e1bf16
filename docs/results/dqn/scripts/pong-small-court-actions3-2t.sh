#!/usr/bin/env bash
# Pong, `--dqn-preset small` (the court crop, the update on both cores) with 3 actions (`--actions 0,2,3`: NOOP,
# RIGHT, LEFT), ${STEPS:-900000} steps — what fits in 30 minutes on this machine — seed ${SEED:-1} (issue 15,
# tenth session, 2026-12-24). Resumable: run again with the same --out.
S=${SEED:-1}
N=${STEPS:-900000}
exec env LD_LIBRARY_PATH=target/mujoco-3.17.0/lib ${SERL_BENCH:-target/release/serl-bench} train --algo dqn --env pong \
  --steps $N --seed $S --out docs/results/dqn/pong-small-court-actions3-2t-s$S-$((N / 1000))k --dqn-preset small \
  --actions 0,2,3
