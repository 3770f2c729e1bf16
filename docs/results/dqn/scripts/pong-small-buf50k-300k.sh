#!/usr/bin/env bash
# Pong, `--dqn-preset small` with a 50k-transition buffer instead of 10k (issue 15, eighth session, 2026-12-22):
# does a longer memory lift the small preset's plateau at -13? Resumable: run again with the same --out.
exec env LD_LIBRARY_PATH=target/mujoco-3.17.0/lib target/release/serl-bench train --algo dqn --env pong \
  --steps 300000 --seed 1 --out docs/results/dqn/pong-small-buf50k-300k \
  --dqn-preset small --dqn buffer_size=50000
