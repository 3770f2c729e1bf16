#!/usr/bin/env python3
"""What `lapse.blend = "switch"` scores, read off a run made with `blend = "mode"` where that is exact
(or with `switch` before 2026-12-17, when Alg. 4's pruning could drop the member the switch follows and
the switch fell back to the mode).

Both blends act with one member: mode with the heaviest member of Eq. 8's mixture, switch with π_{n-1} ∘ g_n
when κ_n ≥ ½ and with π^off_n otherwise. Training never reads the blend, only acting does, so while the two
pick the same member at every stage, D_n, every trained component, every κ and every evaluation are the same.
At the first stage where they differ, the switch's policy is the member the mode run evaluated alone as a
variant (`variants.recon` is π_{n-1} ∘ g_n, `variants.offline` is π^off_n, same evaluation seeds). If that is
the last stage, the switch's score follows exactly; before it, the stages after it need a run of their own.

    tools/switch_from_mode.py docs/results/lapse/issue13/runs/linear-*/

The member that acted at a stage is identified by its return being equal to one variant's (bit for bit).
"""
import json
import sys
from pathlib import Path


def member(stage):
    v = stage["variants"]
    hits = [k for k in ("recon", "offline") if k in v and v[k] == stage["j"]]
    return hits[0] if len(hits) == 1 else "?"


def derive(seed):
    stages = seed["stages"]
    j0 = seed["pi0"]["j0"]
    js = [s["j"] for s in stages]
    for i, s in enumerate(stages):
        switch = "recon" if s["report"]["kappa"] >= 0.5 else "offline"
        mode = member(s)
        if mode == "?":
            return None, f"stage {i + 1}: the acting member not identified"
        if switch != mode:
            if i + 1 < len(stages):
                return None, f"differs at stage {i + 1} of {len(stages)}: needs a run"
            js[i] = s["variants"][switch]
            return 100 * sum(js) / j0 / len(js), f"differs at stage {i + 1}: {mode} → {switch}"
    return 100 * sum(js) / j0 / len(js), "same member at every stage"


def main():
    print("| run | seed | as run | switch | how |")
    print("|---|---|---|---|---|")
    for d in sys.argv[1:]:
        r = json.loads((Path(d) / "results.json").read_text())
        for seed in r["seeds"]:
            if len(seed["stages"]) != 5:
                continue
            score, how = derive(seed)
            cell = f"{score:.1f}" if score is not None else "—"
            print(f"| {Path(d).name} | {seed['seed']} | {seed['score']:.1f} | {cell} | {how} |")


if __name__ == "__main__":
    main()
