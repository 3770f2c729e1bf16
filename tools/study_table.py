#!/usr/bin/env python3
"""Per-seed study tables from finished serl-bench run folders (their results.json).

    tools/study_table.py LABEL=RUN[,RUN...] [LABEL=RUN...] [--kappa]

A run still going is read from its seed-*/state.json (its rows say "(running)").

Prints one Markdown row per (label, seed): J_0, J_n / J_0 per stage in % (the component
policies π^recon and π^off in brackets, as "r/o", where the run evaluated them), optionally κ per
stage, and the normalised score 100 · (1/N) Σ_n J_n / J_0 (§4.2, as results.json has it); then
one row per label with the mean ± sample std (n − 1) of the score over its seeds, the same
statistic `serl-bench report` prints. Reads only; every number comes from results.json.
"""
import json
import statistics
import sys
from pathlib import Path


def seeds_of(run):
    """The seeds of a finished run (results.json) or of one still going (seed-*/state.json)."""
    res = Path(run) / "results.json"
    if res.is_file():
        seeds = json.loads(res.read_text())["seeds"]
    else:
        seeds = [json.loads(p.read_text()) for p in sorted(Path(run).glob("seed-*/state.json"))]
    return [s for s in seeds if s.get("pi0") and s.get("stages")]


def pct(x, j0):
    return f"{100 * x / j0:.0f}"


def stage_cell(st, j0):
    cell = pct(st["j"], j0)
    v = st.get("variants") or {}
    parts = [pct(v[k], j0) if isinstance(v.get(k), (int, float)) else "–" for k in ("recon", "offline")]
    if any(p != "–" for p in parts):
        cell += f" ({'/'.join(parts)})"
    return cell


def main(argv):
    kappa = "--kappa" in argv
    groups = [a.split("=", 1) for a in argv if not a.startswith("--")]
    if not groups or any(len(g) != 2 for g in groups):
        sys.exit(__doc__)
    n_stages = 5
    head = ["label", "seed", "J_0"] + [f"stage {i}" for i in range(1, n_stages + 1)]
    if kappa:
        head.append("κ per stage")
    head.append("score")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    summary = []
    for label, runs in groups:
        scores = []
        for run in runs.split(","):
            for s in seeds_of(run):
                j0 = s["pi0"]["j0"]
                st = s["stages"]
                cells = [stage_cell(x, j0) for x in st] + ["…"] * (n_stages - len(st))
                row = [label, str(s["seed"]), f"{j0:,.0f}"] + cells
                if kappa:
                    row.append(" / ".join(f"{x['report'].get('kappa', float('nan')):.2f}" for x in st))
                done = len(st) == n_stages
                row.append(f"{s['score']:.1f}" if done and "score" in s else "(running)")
                print("| " + " | ".join(row) + " |")
                if done and "score" in s:
                    scores.append(s["score"])
        summary.append((label, scores))
    print()
    print("| label | seeds | score mean ± sample std |")
    print("|---|---|---|")
    for label, sc in summary:
        if len(sc) > 1:
            cell = f"{statistics.mean(sc):.1f} ± {statistics.stdev(sc):.1f}"
        elif sc:
            cell = f"{sc[0]:.1f} (n=1)"
        else:
            cell = "–"
        print(f"| {label} | {len(sc)} | {cell} |")


if __name__ == "__main__":
    main(sys.argv[1:])
