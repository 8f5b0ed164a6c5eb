#!/usr/bin/env python3
"""The policy's decisions and the play episodes over a run, from its actors' logs.

Actors log two lines every 1000 env steps (actor/src/actor_loop/decisions.rs, episodes.rs):
- the curious policy's decisions by kind of state (play, object in view, no object): the mean σ,
  its spread over the K candidates, the effective number of candidates exp H(π), σ of the chosen
  candidate above the mean; in play the force |f| chosen against the candidates' mean (units of
  f_max; uniform candidates average 0.96); σ of moves towards the object in view minus away;
- every variant's play episodes: how many, how long, what ended them (scene end, the object thrown
  up, out of reach, the agent turning away, out of view), and the steps facing a wall < 1 m away.

This weights each line by its counts, per window of policy versions.

Usage: scripts/decisions.py RUN_DIR [--window 1000]
"""

import argparse
import glob
import math
import os
import re
import sys

DECISIONS = "policy decisions by state"
EPISODES = "play episodes:"
FIELD = re.compile(r"(\w+)=(\S+)")
KINDS = ("play", "view", "none")
STATS = ("sigma", "spread", "effective", "chosen_gain")
ENDINGS = ("scene", "airborne", "reach", "turned", "view")
LENGTHS = ("1", "2_4", "5_9", "10_39", "40")


def lines(run_dir, marker):
    """Each matching log line of the run's actors as a dict of its fields."""
    logs = sorted(glob.glob(os.path.join(run_dir, "logs", "actor-*.log")))
    for path in logs:
        with open(path, errors="replace") as f:
            for line in f:
                if marker in line:
                    yield dict(FIELD.findall(line))


def number(fields, key):
    """A field as a float (NaN when absent or NaN), so logs from before a field existed still read."""
    try:
        return float(fields.get(key, "NaN"))
    except ValueError:
        return math.nan


class Mean:
    """A weighted mean that ignores NaN entries."""

    def __init__(self):
        self.w, self.s = 0.0, 0.0

    def add(self, x, w):
        if w > 0 and not math.isnan(x):
            self.w += w
            self.s += w * x

    def value(self):
        return self.s / self.w if self.w > 0 else math.nan


def decisions(run_dir, window):
    """window -> {kind: {"n": n, stat: Mean}, "push_chosen", "push_candidates", "view_minus_none": Mean}."""
    table = {}
    for fields in lines(run_dir, DECISIONS):
        row = table.setdefault(int(fields["policy_version"]) // window, {})
        for kind in KINDS:
            n = int(fields[f"{kind}_n"])
            acc = row.setdefault(kind, {"n": 0, **{s: Mean() for s in STATS + ("toward",)}})
            acc["n"] += n
            for stat in STATS:
                acc[stat].add(number(fields, f"{kind}_{stat}"), n)
            if kind in ("play", "view"):
                acc["toward"].add(number(fields, f"{kind}_toward"), n)
        n_play = int(fields["play_n"])
        row.setdefault("push_chosen", Mean()).add(number(fields, "play_push_chosen"), n_play)
        row.setdefault("push_candidates", Mean()).add(number(fields, "play_push_candidates"), n_play)
        # σ with the object in view minus σ with none, where one actor's line has both.
        gap = number(fields, "view_sigma") - number(fields, "none_sigma")
        row.setdefault("view_minus_none", Mean()).add(gap, min(int(fields["view_n"]), int(fields["none_n"])))
    return table


def episodes(run_dir, window):
    """window -> summed counts of the episode lines."""
    table = {}
    keys = ["steps", "facing_wall", "facing_wall_alone", "play_at_wall", "episodes", "play_steps"] + [f"len_{l}" for l in LENGTHS] + [f"end_{e}" for e in ENDINGS]
    for fields in lines(run_dir, EPISODES):
        row = table.setdefault(int(fields["policy_version"]) // window, {k: 0 for k in keys + ["longest"]})
        for k in keys:
            row[k] += int(fields.get(k, 0))  # facing_wall_alone came later
        row["longest"] = max(row["longest"], int(fields["longest"]))
    return table


def summary(run_dir, lo, hi, window=1000):
    """Means over policy versions [lo, hi): the instruments a rung is judged by (NaN when absent)."""
    d, e = decisions(run_dir, window), episodes(run_dir, window)
    out = {}
    chosen, cands, vmn, tow = Mean(), Mean(), Mean(), Mean()
    for w, row in d.items():
        if lo <= w * window < hi:
            chosen.add(row["push_chosen"].value(), row["push_chosen"].w)
            cands.add(row["push_candidates"].value(), row["push_candidates"].w)
            vmn.add(row["view_minus_none"].value(), row["view_minus_none"].w)
            tow.add(row["view"]["toward"].value(), row["view"]["toward"].w)
    out.update(push_chosen=chosen.value(), push_candidates=cands.value(), view_minus_none=vmn.value(), view_toward=tow.value())
    tot = {}
    for w, row in e.items():
        if lo <= w * window < hi:
            for k, v in row.items():
                tot[k] = max(tot.get(k, 0), v) if k == "longest" else tot.get(k, 0) + v
    n = tot.get("episodes", 0)
    out["episodes"] = n
    out["mean_length"] = tot["play_steps"] / n if n else math.nan
    out["longest"] = tot.get("longest", 0)
    for end in ENDINGS:
        out[f"end_{end}"] = tot[f"end_{end}"] / n if n else math.nan
    out["facing_wall"] = tot["facing_wall"] / tot["steps"] if tot.get("steps") else math.nan
    out["play_at_wall"] = tot["play_at_wall"] / tot["play_steps"] if tot.get("play_at_wall") and tot.get("play_steps") else math.nan
    out["facing_wall_alone"] = tot["facing_wall_alone"] / tot["steps"] if tot.get("facing_wall_alone") else math.nan
    return out


def cell(x, fmt="6.2f"):
    return f"{'-':>{int(fmt.split('.')[0])}}" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir")
    ap.add_argument("--window", type=int, default=1000, help="policy versions per row")
    args = ap.parse_args()
    if not glob.glob(os.path.join(args.run_dir, "logs", "actor-*.log")):
        sys.exit(f"decisions.py: no actor logs in {args.run_dir}/logs")
    d, e = decisions(args.run_dir, args.window), episodes(args.run_dir, args.window)
    if not d and not e:
        sys.exit(f"decisions.py: no '{DECISIONS}' or '{EPISODES}' lines in {args.run_dir}/logs (logs from before they existed)")
    if d:
        print("Decisions (σ in units of the horizon's steps; gain = σ chosen − mean; |f| chosen / candidates in play;")
        print("toward = σ towards the object in view − away; view−none = σ with an object in view − σ with none)")
        print(f"{'versions':>13} | " + " | ".join(f"{k:^34}" for k in ("play", "object in view", "no object in view")) + " | " + f"{'|f| ch/cand':^13} {'toward':>6} {'v−none':>6}")
        print(f"{'':>13} | " + " | ".join(f"{'share':>6} {'σ':>6} {'spread':>6} {'eff.K':>6} {'gain':>6}" for _ in KINDS) + " |")
        for w in sorted(d):
            row = d[w]
            total = sum(row[k]["n"] for k in KINDS)
            cells = []
            for kind in KINDS:
                acc = row[kind]
                if acc["n"] == 0:
                    cells.append(f"{'-':>6} " + " ".join(f"{'-':>6}" for _ in STATS))
                    continue
                cells.append(f"{100 * acc['n'] / total:5.1f}% " + " ".join(cell(acc[s].value()) for s in STATS))
            extra = f"{cell(row['push_chosen'].value(), '5.2f')} / {cell(row['push_candidates'].value(), '5.2f')} {cell(row['view']['toward'].value())} {cell(row['view_minus_none'].value())}"
            print(f"{w * args.window:>6}-{(w + 1) * args.window:<6} | " + " | ".join(cells) + " | " + extra)
    if e:
        print("\nPlay episodes (ended in the window): count, mean and longest length in steps, share by length,")
        print("share by what ended them, and the share of steps facing a wall < 1 m away (alone: with no object in view)")
        print(f"{'versions':>13} | {'count':>6} {'mean':>6} {'max':>5} | " + " ".join(f"{'len ' + l:>7}" for l in LENGTHS) + " | " + " ".join(f"{e_:>8}" for e_ in ENDINGS) + f" | {'wall':>6} {'alone':>6}")
        for w in sorted(e):
            row = e[w]
            n = row["episodes"]
            share = lambda k: cell(100 * row[k] / n if n else math.nan, "6.1f") + "%"
            mean = row["play_steps"] / n if n else math.nan
            wall = 100 * row["facing_wall"] / row["steps"] if row["steps"] else math.nan
            alone = 100 * row["facing_wall_alone"] / row["steps"] if row["steps"] and row["facing_wall_alone"] else math.nan
            print(
                f"{w * args.window:>6}-{(w + 1) * args.window:<6} | {n:>6} {cell(mean, '6.1f')} {row['longest']:>5} | "
                + " ".join(share(f"len_{l}") for l in LENGTHS) + " | " + " ".join(f" {share(f'end_{x}')}" for x in ENDINGS)
                + f" | {cell(wall, '5.1f')}% {cell(alone, '5.1f')}%"
            )


if __name__ == "__main__":
    main()
