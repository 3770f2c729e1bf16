#!/usr/bin/env bash
# Pong, small net, one update per agent step, 10k buffer, 3-step, uniform replay (ablation of the per run) (issue 15, 2026-12-22).
# Resumable: run again with the same --out.
exec env LD_LIBRARY_PATH=target/mujoco-3.17.0/lib target/release/serl-bench train --algo dqn --env pong \
  --steps 300000 --seed 1 --out docs/results/dqn/pong-small-tf1-uniform-300k \
  --dqn n_step=3 --dqn train_freq=1 --dqn buffer_size=10000 --dqn learning_starts=10000 --dqn eps_fraction=0.33 \
  --dqn 'conv=[{"channels":16,"kernel":4,"stride":2},{"channels":16,"kernel":3,"stride":2}]' --dqn 'hidden=[128]'
