#!/usr/bin/env python3
"""Mean episodic training return per bin of agent steps, from run folders' metrics.csv:
    ./returns-per-bin.py 100000 docs/results/dqn/pong-preset-stack2-s1-2000k ...
prints `<run> 0k:-20.4 100k:-19.3 ...` (an episode counts in the bin of the step it ended at)."""
import csv
import sys

size = int(sys.argv[1])
for run in sys.argv[2:]:
    bins = {}
    with open(run + "/metrics.csv") as f:
        for row in csv.DictReader(f):
            if row["episodic_return"]:
                bins.setdefault(int(row["step"]) // size, []).append(float(row["episodic_return"]))
    print(run, " ".join(f"{k * size // 1000}k:{sum(v) / len(v):.1f}" for k, v in sorted(bins.items())))
