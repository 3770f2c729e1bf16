#!/usr/bin/env python3
"""Make the Gymnasium reference traces that tests/parity.rs replays.

Requires gymnasium==1.4.0 with its MuJoCo extras and mujoco==3.17.0:
    pip install "gymnasium[mujoco]==1.4.0" mujoco==3.17.0
For each trace: gym.make(id) (TimeLimit 1000 included), reset(seed), set_state(qpos, qvel) (which
runs mj_forward), then step float32 actions, recording obs / reward / terminated / truncated, until
the actions run out or a step terminates or truncates. Writes tests/fixtures/parity/<name>.json.

    python3 tools/make_parity_traces.py [OUT_DIR]
"""
import json
import sys
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np

assert gym.__version__ == "1.4.0", gym.__version__
assert mujoco.__version__ == "3.17.0", mujoco.__version__


def trace(name, env_id, seed, steps, action_scale=1.0, qpos_shift=None, qvel_shift=None, extra_noise=0.0, kwargs=None):
    env = gym.make(env_id, **(kwargs or {}))
    env.reset(seed=seed)
    u = env.unwrapped
    rng = np.random.default_rng(1000 + seed)
    qpos = u.data.qpos.copy() + extra_noise * rng.standard_normal(u.model.nq)
    qvel = u.data.qvel.copy() + extra_noise * rng.standard_normal(u.model.nv)
    for i, v in (qpos_shift or {}).items():
        qpos[i] += v
    for i, v in (qvel_shift or {}).items():
        qvel[i] += v
    u.set_state(qpos, qvel)
    obs0 = u._get_obs()
    nu = env.action_space.shape[0]
    actions = (action_scale * rng.uniform(-1.0, 1.0, size=(steps, nu))).astype(np.float32)
    out = []
    taken = []
    for a in actions:
        obs, r, term, trunc, _ = env.step(a)
        taken.append([float(x) for x in a])
        out.append({"obs": [float(x) for x in obs], "reward": float(r), "terminated": bool(term), "truncated": bool(trunc)})
        if term or trunc:
            break
    return {
        "name": name, "env": env_id, "kwargs": kwargs or {}, "gymnasium": gym.__version__, "mujoco": mujoco.__version__, "seed": seed,
        "state": {"qpos": [float(x) for x in qpos], "qvel": [float(x) for x in qvel]},
        "obs0": [float(x) for x in obs0], "actions": taken, "steps": out,
    }


TRACES = [
    # name, id, seed, steps, options
    ("hopper_small_actions_terminates", "Hopper-v5", 0, 400, dict(action_scale=0.3)),
    ("hopper_out_of_range_actions_terminates", "Hopper-v5", 2, 400, dict(action_scale=2.0)),
    ("hopper_no_termination_400", "Hopper-v5", 1, 400,
     dict(action_scale=1.0, extra_noise=0.05, kwargs={"terminate_when_unhealthy": False})),
    ("halfcheetah_truncates_at_1000", "HalfCheetah-v5", 0, 1000, dict(action_scale=1.0)),
    ("halfcheetah_out_of_range_actions", "HalfCheetah-v5", 1, 300, dict(action_scale=1.7, extra_noise=0.2)),
    ("walker2d_small_actions_terminates", "Walker2d-v5", 0, 400, dict(action_scale=0.3)),
    ("walker2d_no_termination_400", "Walker2d-v5", 1, 400,
     dict(action_scale=1.0, extra_noise=0.05, kwargs={"terminate_when_unhealthy": False})),
    ("ant_random_terminates", "Ant-v5", 0, 300, dict(action_scale=1.0)),
    ("ant_jump_terminates", "Ant-v5", 1, 300, dict(action_scale=0.5, qvel_shift={2: 3.0})),
    ("ant_no_termination_300", "Ant-v5", 2, 300,
     dict(action_scale=1.5, kwargs={"terminate_when_unhealthy": False})),
]


def main():
    out_dir = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent.parent / "tests/fixtures/parity"
    out_dir.mkdir(parents=True, exist_ok=True)
    for name, env_id, seed, steps, kw in TRACES:
        t = trace(name, env_id, seed, steps, **kw)
        last = t["steps"][-1]
        (out_dir / f"{name}.json").write_text(json.dumps(t, separators=(",", ":")))
        print(f"{name}: {len(t['steps'])} steps, terminated={last['terminated']} truncated={last['truncated']}")


if __name__ == "__main__":
    main()
