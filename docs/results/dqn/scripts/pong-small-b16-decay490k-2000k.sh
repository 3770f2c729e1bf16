#!/usr/bin/env bash
# Pong, `--dqn-preset small` as of the tenth session with the eleventh session's two screened changes together:
# batch 16 (1.65x the agent steps/s) and Adam's rate decayed from 1e-4 to 1e-5 over the first 490k steps after
# learning starts, then held; both cores, 2M steps — the 30-minute budget on a 2.6 GHz two-core machine —
# seed ${SEED:-1} (issue 15, 2026-12-24). Resumable: run again with the same --out.
S=${SEED:-1}
exec env LD_LIBRARY_PATH=target/mujoco-3.17.0/lib ${SERL_BENCH:-target/release/serl-bench} train --algo dqn --env pong \
  --steps 2000000 --seed $S --out docs/results/dqn/pong-small-b16-decay490k-s$S-2000k --dqn-preset small \
  --dqn batch_size=16 --dqn learning_rate_decay_steps=490000
