#!/usr/bin/env bash
# Pong, `--dqn-preset small` (with its 50k buffer), seed 3 (issue 15, eighth session, 2026-12-22): a third seed of
# the preset. Resumable: run again with the same --out.
exec env LD_LIBRARY_PATH=target/mujoco-3.17.0/lib target/release/serl-bench train --algo dqn --env pong \
  --steps 300000 --seed 3 --out docs/results/dqn/pong-small-s3-300k --dqn-preset small
