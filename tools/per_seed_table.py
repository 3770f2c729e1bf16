#!/usr/bin/env python3
"""Per-seed, per-stage Markdown table of finished or partial protocol run folders (results.json, or the
per-seed state.json of a run still going):  tools/per_seed_table.py runs/v3/*"""
import json, os, sys

def seeds(run):
    p = os.path.join(run, "results.json")
    if os.path.isfile(p):
        r = json.load(open(p))
        return r["label"], r["env"], r["seeds"]
    cfg = open(os.path.join(run, "config.toml")).read() if os.path.isfile(os.path.join(run, "config.toml")) else ""
    out = []
    for d in sorted(os.listdir(run)):
        sp = os.path.join(run, d, "state.json")
        if d.startswith("seed-") and os.path.isfile(sp):
            out.append(json.load(open(sp)))
    env = next((l.split("=")[1].strip().strip('"') for l in cfg.splitlines() if l.startswith("env")), "?")
    return os.path.basename(run), env, out

print("| run | env | seed | J_0 | J_1 / … / J_5 | κ_1 / … / κ_5 | score |")
print("|---|---|---|---|---|---|---|")
for run in sys.argv[1:]:
    label, env, ss = seeds(run)
    for s in ss:
        if not s.get("pi0"):
            continue
        j0 = s["pi0"]["j0"]
        st = s.get("stages", [])
        js = " / ".join(f"{x['j']:.0f}" for x in st)
        ks = " / ".join(
            "—" if x["report"].get("kappa") is None else f"{x['report']['kappa']:.2f}" for x in st
        )
        score = s.get("score")
        sc = f"{score:.1f}" if score is not None else f"({len(st)}/5 stages)"
        print(f"| {label} | {env} | {s['seed']} | {j0:.0f} | {js} | {ks} | {sc} |")
