#!/usr/bin/env bash
# Pong, `--dqn-preset small` with a 50k buffer, seed 2 (issue 15, eighth session, 2026-12-22): the second seed of
# pong-small-buf50k-300k. Resumable: run again with the same --out.
exec env LD_LIBRARY_PATH=target/mujoco-3.17.0/lib target/release/serl-bench train --algo dqn --env pong \
  --steps 300000 --seed 2 --out docs/results/dqn/pong-small-buf50k-s2-300k --dqn-preset small --dqn buffer_size=50000
