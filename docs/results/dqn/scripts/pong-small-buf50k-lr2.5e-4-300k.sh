#!/usr/bin/env bash
# Pong, `--dqn-preset small` with a 50k-transition buffer and Adam at 2.5e-4 instead of 1e-4 (issue 15, eighth
# session, 2026-12-22): does a faster learning rate bring the rise earlier? Resumable: run again with the same --out.
exec env LD_LIBRARY_PATH=target/mujoco-3.17.0/lib target/release/serl-bench train --algo dqn --env pong \
  --steps 300000 --seed 1 --out docs/results/dqn/pong-small-buf50k-lr2.5e-4-300k \
  --dqn-preset small --dqn buffer_size=50000 --dqn learning_rate=0.00025
