#!/usr/bin/env bash
# Pong, `--dqn-preset small` as of the tenth session (the court crop, NOOP/RIGHT/LEFT, Adam decayed from 1e-4 to
# 1e-5, the update on both cores), 1.1M steps — 30 minutes on a 2.6 GHz two-core machine — seed ${SEED:-2}
# (issue 15, 2026-12-24). Seed 1 of the same settings is pong-small-court-actions3-2t-lrdecay-s1-1100k.
# The preset changed in the eleventh session (batch 16, the decay over 490k steps): the two --dqn settings below
# restore the tenth session's.
# Resumable: run again with the same --out.
S=${SEED:-2}
exec env LD_LIBRARY_PATH=target/mujoco-3.17.0/lib ${SERL_BENCH:-target/release/serl-bench} train --algo dqn --env pong \
  --steps 1100000 --seed $S --out docs/results/dqn/pong-small-preset-s$S-1100k --dqn-preset small \
  --dqn batch_size=32 --dqn learning_rate_decay_steps=null
