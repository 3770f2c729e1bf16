#!/usr/bin/env python3
"""Study (issue 13): how well do the protocol's 10 evaluation episodes estimate J_0, the normaliser of every score?

For each cached pi_0 (a `--cache` folder's `<Env>-v5-<key>-s<seed>` entries) this evaluates the policy over N
episodes (default 50) with the protocol's J_0 seeds (1_000_000 + 1000 * seed + i, episode i; the first 10 are
exactly the protocol's J_0 episodes) and prints, per task and seed: J_0 over 10 and over N episodes, the std over
N, the 95 % half-width of the 10-episode mean, and the factor J_0(10) / J_0(N) by which a score normalised by the
10-episode J_0 would change if the N-episode one were used.

    python3 j0_episodes.py SERL_BENCH CACHE KEY [EPISODES [ENV,…]] > table.md

Standard library only. `serl-bench eval` is deterministic (same seed, same returns), so the table is reproducible.
"""

import json
import math
import re
import statistics
import subprocess
import sys
from pathlib import Path

ENVS = {"Hopper-v5": "hopper", "Walker2d-v5": "walker2d", "HalfCheetah-v5": "halfcheetah", "Ant-v5": "ant"}


def evaluate(binary, policy, env, seed, episodes):
    out = subprocess.run(
        [binary, "eval", "--policy", str(policy), "--env", env, "--episodes", str(episodes),
         "--seed", str(1_000_000 + 1000 * seed), "--attack-eps", "0"],
        check=True, capture_output=True, text=True,
    ).stdout
    return json.loads(out.strip().splitlines()[-1])["returns"]


def main():
    binary, cache, key = sys.argv[1], Path(sys.argv[2]), sys.argv[3]
    episodes = int(sys.argv[4]) if len(sys.argv) > 4 else 50
    only = sys.argv[5].split(",") if len(sys.argv) > 5 else None
    print(f"| task | seed | J_0 (10 ep.) | J_0 ({episodes} ep.) | std ({episodes}) | ±95 % of the 10-ep. mean "
          f"| min ({episodes}) | J_0(10) / J_0({episodes}) |")
    print("|---|---|---|---|---|---|---|---|")
    for env, alias in ENVS.items():
        if only and env not in only:
            continue
        entries = [p for p in cache.glob(f"{env}-{key}-s*") if re.fullmatch(r".*-s\d+", p.name)]
        for entry in sorted(entries, key=lambda p: int(p.name.rsplit("-s", 1)[1])):
            if not (entry / "done").exists():
                continue
            seed = int(entry.name.rsplit("-s", 1)[1])
            r = evaluate(binary, entry, alias, seed, episodes)
            j10, jn, sd = statistics.mean(r[:10]), statistics.mean(r), statistics.stdev(r)
            half = 2.262 * statistics.stdev(r[:10]) / math.sqrt(10)  # Student t, 9 d.o.f.
            print(f"| {env} | {seed} | {j10:.1f} | {jn:.1f} | {sd:.1f} | {half:.1f} ({100 * half / j10:.1f} %) "
                  f"| {min(r):.1f} | {j10 / jn:.4f} |", flush=True)


if __name__ == "__main__":
    main()
