#!/usr/bin/env python3
"""Two Pong settings compared seed by seed on the 40-game score of issue 15:
    ./paired-seeds.py docs/results/dqn/pong-preset-epsfrac01875-2t-s{}-800k \\
                      docs/results/dqn/pong-preset-tall56x32-timed-2t-s{}-800k 1 2 3 4 5
`{}` in each pattern is replaced by the seed. A run's 40 games are its own 10 final greedy games
(summary.json's `eval_returns`) and 30 more from
`serl-bench eval --env pong --policy RUN --episodes 30 --seed 2000 --attack-eps 0 > RUN/eval-30-seed2000.json`.
Prints each seed's two scores, their difference and wall time, then the means and the paired differences' mean,
standard deviation and standard error: with n seeds, a change is seen only where the mean difference stands
well clear of its standard error (twenty-first session: sd 1.8 points for ε over 150k against 100k steps)."""
import json
import statistics
import sys


def score(run):
    """The 40-game mean of a run folder and its training minutes; a missing file is named."""
    try:
        summary = json.load(open(f"{run}/summary.json"))
        more = json.load(open(f"{run}/eval-30-seed2000.json"))["returns"]
    except FileNotFoundError as e:
        sys.exit(f"{run}: {e.filename} is missing (a finished run and its 30 extra games are needed)")
    games = summary["eval_returns"] + more
    if len(games) != 40:
        sys.exit(f"{run}: {len(games)} games, not 40 (its own 10 and 30 more)")
    return sum(games) / 40, summary["wall_s"] / 60


def main(args):
    if len(args) < 3 or "{}" not in args[0] or "{}" not in args[1]:
        sys.exit(__doc__)
    a_pat, b_pat, seeds = args[0], args[1], args[2:]
    diffs, a_all, b_all = [], [], []
    print("seed | A | B | A − B | A's wall (min)")
    for seed in seeds:
        (a, wall), (b, _) = score(a_pat.format(seed)), score(b_pat.format(seed))
        a_all.append(a)
        b_all.append(b)
        diffs.append(a - b)
        print(f"{seed} | {a:+.3f} | {b:+.3f} | {a - b:+.3f} | {wall:.1f}")
    print(f"mean | {statistics.mean(a_all):+.3f} | {statistics.mean(b_all):+.3f} | {statistics.mean(diffs):+.3f} |")
    if len(diffs) > 1:
        sd = statistics.stdev(diffs)
        print(f"paired differences: sd {sd:.2f}, standard error {sd / len(diffs) ** 0.5:.2f} over {len(diffs)} seeds")


if __name__ == "__main__":
    main(sys.argv[1:])
