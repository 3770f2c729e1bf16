#!/usr/bin/env bash
# Pong, `--dqn-preset small` on 56 × 56 frames instead of 42 × 42, seed 1 (issue 15, ninth session, 2026-12-22):
# does a finer frame move the plateau at −13? Resumable: run again with the same --out.
exec env LD_LIBRARY_PATH=target/mujoco-3.17.0/lib ${SERL_BENCH:-target/release/serl-bench} train --algo dqn --env pong \
  --steps 300000 --seed 1 --out docs/results/dqn/pong-small-screen56-300k --dqn-preset small --screen 56
