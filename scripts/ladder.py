#!/usr/bin/env python3
"""The rungs' figures: each curious run of a plan against its random twin (same rung, same seed).

For every run named `<rung>-<variant>-s<seed>` in the plan, from its metrics.csv and its actors'
logs: updates done; the play share over the last tenth of its target; for a curious run, that
share over its twin's, the time to attention (the end of the first 2,000-update window whose play
share is at least 3x the twin's mean share) and the fade (the lowest 2,000-update window wholly
after attention over the mean share after attention: "no fade" is >= 0.5); and, over the last tenth,
the instruments of scripts/decisions.py (episode length and endings, pushes, σ gaps, walls).

Usage: scripts/ladder.py [--plan results/cpu/ladder.toml] [--markdown]
"""

import argparse
import csv
import math
import os
import re
import sys
import tomllib

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import decisions  # noqa: E402

WINDOW = 2000
# Rungs whose change cannot alter a random policy's play (what the walls look like: its actions
# never depend on the frames) are judged against the twin of the rung they build on.
TWIN_RUNG = {"R2a": "R1", "R3": "R1", "R4": "R1"}
ATTENTION_RATIO = 3.0
NAME = re.compile(r"^(?P<rung>.+)-(?P<variant>[A-Z]+-(SP|RP))-s(?P<seed>\d+)$")


def points(run_dir):
    """Update -> (learner minutes, play share), the later row winning (a resume redoes updates)."""
    path = os.path.join(run_dir, "metrics.csv")
    if not os.path.exists(path):
        return []
    by_update, offset, last = {}, 0.0, 0.0
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            try:
                u, wall, play = int(row["update"]), float(row["wall_s"]), float(row["play_frequency"])
            except (ValueError, TypeError, KeyError):
                continue  # a row a crash cut short
            if wall < last:
                offset += last
            last = wall
            by_update[u] = ((offset + wall) / 60.0, play)
    return sorted((u, m, p) for u, (m, p) in by_update.items())


def mean(xs):
    xs = list(xs)
    return sum(xs) / len(xs) if xs else math.nan


def windows(pts):
    """(end update, minutes, mean share) of every full window (u − WINDOW, u], sliding by row."""
    out, start, total = [], 0, 0.0
    for i, (u, m, p) in enumerate(pts):
        total += p
        while pts[start][0] + WINDOW <= u:
            total -= pts[start][2]
            start += 1
        if u >= WINDOW:
            out.append((u, m, total / (i + 1 - start)))
    return out


def figures(run_dir, target, twin_share):
    pts = points(run_dir)
    f = {"updates": pts[-1][0] if pts else 0}
    f["last_tenth"] = mean(p for u, _, p in pts if u > 0.9 * target)
    f["attention"] = f["fade"] = None
    if twin_share is not None and not math.isnan(twin_share):
        ws = windows(pts)
        first = next((w for w in ws if w[2] >= ATTENTION_RATIO * twin_share), None)
        if first:
            f["attention"] = (first[0], first[1])
            # Windows that lie wholly after attention, against the mean share after it: the window
            # that crossed the threshold is at ~3x the twin by construction and says nothing of
            # whether play holds.
            after = [w[2] for w in ws if w[0] - WINDOW >= first[0]]
            level = mean(p for u, _, p in pts if u > first[0])
            f["fade"] = min(after) / level if after and level > 0 else math.nan
    # Instruments come per 1,000 policy versions: the window that holds the last tenth.
    lo = int(0.9 * target) // 1000 * 1000
    f.update(decisions.summary(run_dir, lo, target + 1))
    return f


def pct(x):
    return "-" if x is None or math.isnan(x) else f"{100 * x:.1f}%"


def num(x, fmt=".2f"):
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--plan", default="results/cpu/ladder.toml")
    args = ap.parse_args()
    with open(args.plan, "rb") as f:
        plan = tomllib.load(f)
    root = os.path.join(os.path.dirname(args.plan), plan["runs_dir"])
    runs = {r["name"]: r for r in plan["run"]}
    rows = []
    for name, run in runs.items():
        m = NAME.match(name)
        if not m or not os.path.isdir(os.path.join(root, name)):
            continue
        twin_share, twin = None, None
        if m["variant"].endswith("-SP"):
            twin = f"{TWIN_RUNG.get(m['rung'], m['rung'])}-{m['variant'][:-3]}-RP-s{m['seed']}"
            if twin in runs and os.path.isdir(os.path.join(root, twin)):
                twin_share = mean(p for u, _, p in points(os.path.join(root, twin)) if u > 1000)
        f = figures(os.path.join(root, name), run["updates"], twin_share)
        f["twin_share"] = twin_share
        rows.append((name, run["updates"], f))
    if not rows:
        sys.exit(f"ladder.py: no run directories of {args.plan} under {root}")
    head = ["run", "updates", "play, last tenth", "× twin", "attention (updates, min)", "fade", "episode mean len",
            "ended: scene / airborne / reach / turned / view", "|f| chosen / cand.", "σ view − none", "σ toward − away", "facing wall (alone)", "play at a wall"]
    print("| " + " | ".join(head) + " |")
    print("|" + "|".join(" --- " for _ in head) + "|")
    for name, target, f in rows:
        ratio = f["last_tenth"] / f["twin_share"] if f.get("twin_share") else math.nan
        att = f"{f['attention'][0]}, {f['attention'][1]:.1f}" if f["attention"] else "-"
        ends = " / ".join(pct(f[f"end_{e}"]) for e in decisions.ENDINGS)
        cells = [name, f"{f['updates']} of {target}", pct(f["last_tenth"]), num(ratio, ".1f") + "×" if not math.isnan(ratio) else "-",
                 att, num(f["fade"]), num(f["mean_length"], ".1f"), ends,
                 f"{num(f['push_chosen'])} / {num(f['push_candidates'])}", num(f["view_minus_none"]), num(f["view_toward"]),
                 f"{pct(f['facing_wall'])} ({pct(f['facing_wall_alone'])})", pct(f["play_at_wall"])]
        print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
