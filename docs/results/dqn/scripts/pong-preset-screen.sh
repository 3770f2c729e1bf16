#!/usr/bin/env bash
# Pong, `--dqn-preset small` as of the eleventh session (batch 16, Adam decayed from 1e-4 to 1e-5 over 490k steps,
# then held) on ONE thread (update_threads=1), ${STEPS:-2000000} steps, seed ${SEED:-1}, with one change given as
# NAME and raw `train` arguments (issue 15, twelfth session, 2026-12-24):
#   NAME=stack2 ./pong-preset-screen.sh --stack 2
#   NAME=buf200k ./pong-preset-screen.sh --dqn buffer_size=200000
# Two of them run side by side, one core each. Resumable: run again with the same NAME and arguments.
# The twelfth and thirteenth sessions' screens ran with the preset's hidden layer 128 wide (their config.json); the
# preset is 256 wide since, so add `--dqn 'hidden=[128]'` to rerun or resume one of them.
S=${SEED:-1}
N=${STEPS:-2000000}
exec env LD_LIBRARY_PATH=target/mujoco-3.17.0/lib ${SERL_BENCH:-target/release/serl-bench} train --algo dqn --env pong \
  --steps $N --seed $S --out docs/results/dqn/pong-preset-$NAME-s$S-$((N / 1000))k --dqn-preset small \
  --dqn update_threads=1 "$@"
