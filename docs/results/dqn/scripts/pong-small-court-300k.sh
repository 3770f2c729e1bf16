#!/usr/bin/env bash
# Pong, `--dqn-preset small` on the court alone (`--crop 34,0,160,160`: rows 34–193, the scores and walls cut
# before the 42 × 42 resize, 3.8 instead of 5 rows a pixel), seed ${SEED:-1} (issue 15, ninth session, 2026-12-22).
# Resumable: run again with the same --out.
S=${SEED:-1}
exec env LD_LIBRARY_PATH=target/mujoco-3.17.0/lib ${SERL_BENCH:-target/release/serl-bench} train --algo dqn --env pong \
  --steps 300000 --seed $S --out docs/results/dqn/pong-small-court-s$S-300k --dqn-preset small --crop 34,0,160,160
