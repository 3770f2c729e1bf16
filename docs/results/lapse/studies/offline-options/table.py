"""The offline-options study's table (issue 13, causes 3c-3d): score and J_n/J_0 per stage of every run folder in
runs/ (copied from the sweep folders), one row per variant and task, seed 0.
Run from this folder: python3 table.py"""
import glob
import json
import os

here = os.path.dirname(os.path.abspath(__file__))
rows = []
runs = sorted(glob.glob(os.path.join(here, "runs", "*", "results.json")))
# Lapse at the preset on the same pi_0 (issue 13's evidence), as `lapse-preset`.
issue13 = os.path.join(here, "..", "..", "issue13", "runs")
runs += [os.path.join(issue13, f"ridge6-{t}-s0", "results.json") for t in ["hopper", "walker2d"]]
# The Offline preset on HalfCheetah and Ant seed 0 (the baselines' runs; `control` reran Hopper and Walker2d's
# to the digit).
baselines = os.path.join(here, "..", "..", "..", "baselines", "runs")
runs += [os.path.join(baselines, f"offline-{t}-s0", "results.json") for t in ["halfcheetah", "ant"]]
for f in runs:
    d = json.load(open(f))
    name = os.path.basename(os.path.dirname(f)).replace("ridge6-", "lapse-preset-")
    name = name.replace("offline-", "control-")
    variant = name.rsplit("-", 2)[0]
    for s in d["seeds"]:
        st = s["stages"]
        rows.append((d["env"], variant, s["seed"], s["pi0"]["j0"], [100 * x["ratio"] for x in st], s["score"]))
order = ["control", "smooth", "clip", "steps10k", "clip-steps10k", "lapse-preset", "lapse-clip", "lapse-steps10k"]
envs = ["Hopper-v5", "Walker2d-v5", "HalfCheetah-v5", "Ant-v5"]
rows.sort(key=lambda r: (envs.index(r[0]), order.index(r[1]) if r[1] in order else 99))
print("| task | variant | seed | J_0 | stage 1 | stage 2 | stage 3 | stage 4 | stage 5 | score |")
print("|---|---|---|---|---|---|---|---|---|---|")
for env, v, seed, j0, ratios, score in rows:
    cells = " | ".join(f"{r:.0f}" for r in ratios)
    print(f"| {env} | {v} | {seed} | {j0:,.0f} | {cells} | {score:.1f} |")
