#!/usr/bin/env bash
# Pong, `--dqn-preset small` with the default network's width (16@4s2 -> 32@3s2 -> 256), a 50k buffer and Adam at
# 2.5e-4 (issue 15, eighth session, 2026-12-22): the small net's runs plateau at -13 whatever the buffer and the
# learning rate; is it the network's capacity? Resumable: run again with the same --out.
exec env LD_LIBRARY_PATH=target/mujoco-3.17.0/lib target/release/serl-bench train --algo dqn --env pong \
  --steps 200000 --seed 1 --out docs/results/dqn/pong-wide-buf50k-lr2.5e-4-200k \
  --dqn-preset small --dqn buffer_size=50000 --dqn learning_rate=0.00025 \
  --dqn 'conv=[{"channels":16,"kernel":4,"stride":2},{"channels":32,"kernel":3,"stride":2}]' --dqn 'hidden=[256]'
