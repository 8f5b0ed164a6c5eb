#!/usr/bin/env python3
"""The curious policy's decisions over a run, from its actors' logs: per window of policy
versions and kind of state (play, object in view, no object), the mean σ, its spread over the K
candidates, and the effective number of candidates exp H(π). Actors log one line of these means
every 1000 env steps (actor/src/actor_loop/decisions.rs); this weights the lines by their counts.

Usage: scripts/decisions.py RUN_DIR [--window 1000]
"""

import argparse
import glob
import os
import re
import sys

LINE = "policy decisions by state"
FIELD = re.compile(r"(\w+)=(\S+)")
KINDS = ("play", "view", "none")
STATS = ("sigma", "spread", "effective", "chosen_gain")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir")
    ap.add_argument("--window", type=int, default=1000, help="policy versions per row")
    args = ap.parse_args()
    logs = sorted(glob.glob(os.path.join(args.run_dir, "logs", "actor-*.log")))
    if not logs:
        sys.exit(f"decisions.py: no actor logs in {args.run_dir}/logs")
    # window -> kind -> [n, sums of STATS]
    table = {}
    for path in logs:
        with open(path, errors="replace") as f:
            for line in f:
                if LINE not in line:
                    continue
                fields = dict(FIELD.findall(line))
                w = int(fields["policy_version"]) // args.window
                for kind in KINDS:
                    n = int(fields[f"{kind}_n"])
                    if n == 0:
                        continue
                    acc = table.setdefault(w, {}).setdefault(kind, [0] + [0.0] * len(STATS))
                    acc[0] += n
                    for i, stat in enumerate(STATS):
                        acc[1 + i] += n * float(fields[f"{kind}_{stat}"])
    if not table:
        sys.exit(f"decisions.py: no '{LINE}' lines in {args.run_dir}/logs (an RP run, or logs from before they existed)")
    print(f"{'versions':>13} | " + " | ".join(f"{k:^34}" for k in ("play", "object in view", "no object in view")))
    print(f"{'':>13} | " + " | ".join(f"{'share':>6} {'σ':>6} {'spread':>6} {'eff.K':>6} {'gain':>6}" for _ in KINDS))
    for w in sorted(table):
        row = table[w]
        total = sum(acc[0] for acc in row.values())
        cells = []
        for kind in KINDS:
            acc = row.get(kind)
            if acc is None:
                cells.append(f"{'-':>6} " + " ".join(f"{'-':>6}" for _ in STATS))
                continue
            n = acc[0]
            cells.append(f"{100 * n / total:5.1f}% " + " ".join(f"{acc[1 + i] / n:6.2f}" for i in range(len(STATS))))
        lo, hi = w * args.window, (w + 1) * args.window
        print(f"{lo:>6}-{hi:<6} | " + " | ".join(cells))


if __name__ == "__main__":
    main()
