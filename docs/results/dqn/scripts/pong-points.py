#!/usr/bin/env python3
"""How a Pong policy loses its points, from the frames `env render` writes with `--every 1`:
    serl-bench env render --env pong --policy RUN --frames 25000 --every 1 --seed 2000 --out /tmp/frames
    python3 -m venv /tmp/venv && /tmp/venv/bin/pip install pillow numpy
    /tmp/venv/bin/python docs/results/dqn/scripts/pong-points.py /tmp/frames
finds the ball and the agent's paddle by their colours (envs/src/arcade/pong.rs) in every frame. A point ends
when the ball leaves the court; it was lost when the ball was last seen on the agent's side. For a lost point it
prints, at the first frame of the ball's last approach where it is at the paddle's face (x ≥ 136), how far the ball's rows were from
the paddle's rows (0 = they touched, the ball passed the corner) and on which side."""
import glob
import sys

import numpy as np
from PIL import Image

BALL, AGENT = (236, 236, 236), (92, 186, 92)
TOP, BOTTOM, BALL_H, PADDLE_H, FACE = 34, 194, 4, 16, 136


def top_left(frame, colour):
    """The first (row, column) of `colour` inside the court, or None."""
    ys, xs = np.nonzero(np.all(frame[TOP:BOTTOM] == colour, axis=2))
    return None if len(ys) == 0 else (int(ys.min()) + TOP, int(xs.min()))


def lost_point(rally):
    """(side, px) of the ball against the paddle when it last reached the paddle's face."""
    before = [k for k, r in enumerate(rally) if r[0][1] < FACE]
    at = rally[min(before[-1] + 1, len(rally) - 1)] if before else rally[0]
    (ball_y, _), paddle_y = at
    if ball_y + BALL_H <= paddle_y:
        return "above", paddle_y - (ball_y + BALL_H)
    if ball_y >= paddle_y + PADDLE_H:
        return "below", ball_y - (paddle_y + PADDLE_H)
    return "corner", 0


def main(folder):
    won, lost, rally = 0, [], []
    for f in sorted(glob.glob(folder + "/frame-*.png")):
        frame = np.asarray(Image.open(f).convert("RGB"))
        ball, paddle = top_left(frame, BALL), top_left(frame, AGENT)
        if ball is not None:
            rally.append((ball, paddle[0] if paddle else -PADDLE_H))
        elif rally:
            if rally[-1][0][1] < 80:
                won += 1
            else:
                lost.append(lost_point(rally))
            rally = []
    near = sum(1 for _, px in lost if px <= 4)
    print(f"won {won}, lost {len(lost)}; lost within 4 px of the paddle: {near}")
    print("lost, px from the paddle:", " ".join(f"{px}{side[0]}" for side, px in sorted(lost, key=lambda l: l[1])))


if __name__ == "__main__":
    main(sys.argv[1])
