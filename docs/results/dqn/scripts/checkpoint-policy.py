#!/usr/bin/env python3
"""The online Q-network of a DQN run's last checkpoint as a policy folder that `serl-bench eval --policy` reads,
for a greedy score of a run still going or stopped before its end (issue 15, thirteenth session):
    ./checkpoint-policy.py docs/results/dqn/pong-preset-h256-s1-2000k /tmp/h256-s1-at-ck
writes OUT/policy/{net.json,weights.bin} and prints the checkpoint's step. The network's meta (pipeline, actions,
dueling) is the run's config.json, as `train` writes it into a finished run's policy/net.json."""
import json
import shutil
import sys
from pathlib import Path

run, out = Path(sys.argv[1]), Path(sys.argv[2])
cfg = json.loads((run / "config.json").read_text())
state = run / "checkpoint" / "state"
net = json.loads((state / "q" / "net.json").read_text())
keys = ("algo", "crop", "env", "kept_actions", "screen", "stack")
net["meta"] = {k: cfg[k] for k in keys} | {
    "actions": net["layers"][-1]["out"] - (1 if cfg["dqn"]["dueling"] else 0),
    "dueling": cfg["dqn"]["dueling"],
    "trained_as": cfg["algo"],
}
(out / "policy").mkdir(parents=True, exist_ok=True)
(out / "policy" / "net.json").write_text(json.dumps(net, indent=2))
shutil.copy(state / "q" / "weights.bin", out / "policy" / "weights.bin")
print(json.loads((state / "state.json").read_text()).get("steps", "?"))
