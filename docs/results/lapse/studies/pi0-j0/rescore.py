#!/usr/bin/env python3
"""Rescore protocol runs with the 50-episode J_0 of table.md (issue 13's pi_0 study).

The protocol's score is the mean over stages of J_n / J_0, both from 10 episodes. J_0 is common to every stage of
a seed, so its error moves the whole score by the factor J_0(10) / J_0(50); this prints each run's score as
committed and as it reads with the 50-episode J_0 (the J_n stay 10-episode estimates).

    python3 rescore.py table.md RUN...     # RUN: a run folder with results.json
"""

import json
import re
import sys

ENV = {"Hopper-v5", "Walker2d-v5", "HalfCheetah-v5", "Ant-v5"}


def read_table(path):
    j50 = {}
    for line in open(path):
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) >= 4 and cells[0] in ENV and re.fullmatch(r"\d+", cells[1]):
            j50[(cells[0], int(cells[1]))] = float(cells[3])
    return j50


def main():
    j50 = read_table(sys.argv[1])
    print("| run | seed | score (J_0 over 10) | score (J_0 over 50) |")
    print("|---|---|---|---|")
    for run in sys.argv[2:]:
        d = json.load(open(f"{run}/results.json"))
        for s in d["seeds"]:
            key = (d["env"], s["seed"])
            if key not in j50 or len(s["stages"]) != 5:
                continue
            js = [st["j"] for st in s["stages"]]
            old = 100 * sum(js) / len(js) / s["pi0"]["j0"]
            new = 100 * sum(js) / len(js) / j50[key]
            print(f"| {run.rstrip('/').split('/')[-1]} | {s['seed']} | {old:.1f} | {new:.1f} |")


if __name__ == "__main__":
    main()
