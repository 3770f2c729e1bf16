#!/usr/bin/env bash
# Pong, `--dqn-preset small` (the court crop and the two-shard update) on 56 × 56 frames instead of 42 × 42
# (2.9 instead of 3.8 px a pixel), 350k steps, seed ${SEED:-1} (issue 15, ninth session, 2026-12-22): is the
# frame's resolution what holds the court-cropped runs at −6? Resumable: run again with the same --out.
S=${SEED:-1}
exec env LD_LIBRARY_PATH=target/mujoco-3.17.0/lib ${SERL_BENCH:-target/release/serl-bench} train --algo dqn --env pong \
  --steps 350000 --seed $S --out docs/results/dqn/pong-small-court56-2t-s$S-350k --dqn-preset small --screen 56
