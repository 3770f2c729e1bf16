"""Selector vs members (issue 13): for each committed issue-13 run, the score of the executed policy,
of each member alone (the runner's `recon` and `offline` variants, evaluated like π_n at every stage),
and of an oracle that picks the better member per stage.
Run from the repo root: python3 docs/results/lapse/studies/selection-vs-members/oracle.py [PREFIX]
(PREFIX: only the run folders whose name starts with it, e.g. `ridge6-` for the current preset)."""
import glob
import json
import sys

prefix = sys.argv[1] if len(sys.argv) > 1 else ""

print("| run | J_0 | executed | π^recon alone | π^off alone | per-stage oracle | stages the better member acted |")
print("|---|---|---|---|---|---|---|")
for f in sorted(glob.glob(f"docs/results/lapse/issue13/runs/{prefix}*/results.json")):
    d = json.load(open(f))
    name = f.split("/")[-2].replace("candidate-", "preset ")
    for s in d["seeds"]:
        j0, st = s["pi0"]["j0"], s["stages"]
        if any(not {"offline", "recon"} <= x["variants"].keys() for x in st):
            continue  # an ablation (`--no-offline`, `--no-recon`): one member only
        ex = [x["j"] / j0 for x in st]
        rc = [x["variants"]["recon"] / j0 for x in st]
        of = [x["variants"]["offline"] / j0 for x in st]
        best = [max(a, b) for a, b in zip(rc, of)]
        hit = sum(abs(e - b) < 1e-12 for e, b in zip(ex, best))
        m = lambda v: f"{100 * sum(v) / len(v):.1f}"
        print(f"| {name} | {j0:,.0f} | {m(ex)} | {m(rc)} | {m(of)} | {m(best)} | {hit}/{len(st)} |")
