#!/usr/bin/env bash
# Pong, `--dqn-preset small` as it was until the eighth session (a 10k buffer), seed 2 (2026-12-22): the seed-1 run
# (pong-small-tf1-per-300k) on a second seed. Resumable: run again with the same --out.
exec env LD_LIBRARY_PATH=target/mujoco-3.17.0/lib target/release/serl-bench train --algo dqn --env pong \
  --steps 300000 --seed 2 --out docs/results/dqn/pong-small-s2-300k --dqn-preset small --dqn buffer_size=10000
