#!/usr/bin/env bash
# `pong-small-court-actions3-2t.sh` with Adam's rate decayed linearly from 1e-4 to 1e-5 (`--dqn
# learning_rate_end=1e-5`), ${STEPS:-1100000} steps, seed ${SEED:-1} (issue 15, tenth session, 2026-12-24): is the
# plateau at −3 … −8 the constant rate's noise? Resumable: run again with the same --out.
S=${SEED:-1}
N=${STEPS:-1100000}
exec env LD_LIBRARY_PATH=target/mujoco-3.17.0/lib ${SERL_BENCH:-target/release/serl-bench} train --algo dqn --env pong \
  --steps $N --seed $S --out docs/results/dqn/pong-small-court-actions3-2t-lrdecay-s$S-$((N / 1000))k \
  --dqn-preset small --actions 0,2,3 --dqn learning_rate_end=1e-5
