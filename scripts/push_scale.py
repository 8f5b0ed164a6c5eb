#!/usr/bin/env python3
"""Play share against the push scale: where curiosity stops keeping objects.

One point per run and scale: the play share over updates 7,200-8,000 (the window the ladder's rule
for the new default reads, results/cpu/ladder.toml) of the curious agent (ID-SP) and its random
twin (ID-RP), beside a random policy's share in 40 fresh rooms (`actor bench`, mean ± standard
error over rooms, results/cpu/ladder/random-bench.csv). Each run's easy-set ego-motion accuracy
(v_fwd, v_θ) at update 8,000 goes in the table too, since in a gentle world a random agent was
found to learn none.

Writes a markdown table to stdout and, with --svg, the figure (log-log: the shares span 0.3-90%).

Usage: scripts/push_scale.py [--results results/cpu] [--svg results/cpu/ladder/push-scale.svg]
"""

import argparse
import csv
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from ladder import mean, points  # noqa: E402

WINDOW = (7200, 8000)
# Scale (f_max N, tau_max N·m) -> runs, relative to --results. 30 N is the paper's scale (the
# profile's old default, trained by the old campaign with the same code but for the instruments).
SCALES = [
    (4.0, 0.1, {"ID-SP": ["ladder/R1-ID-SP-s0", "ladder/R1-ID-SP-s1"], "ID-RP": ["ladder/R1-ID-RP-s0", "ladder/R1-ID-RP-s1"]}),
    (8.0, 0.2, {"ID-SP": ["ladder/P8-ID-SP-s0"], "ID-RP": ["ladder/P8-ID-RP-s0"]}),
    (15.0, 0.5, {"ID-SP": ["ladder/P15-ID-SP-s0"], "ID-RP": ["ladder/P15-ID-RP-s0"]}),
    (30.0, 1.0, {"ID-SP": ["campaign/ID-SP-s0", "campaign/ID-SP-s1", "campaign/ID-SP-s2"],
                 "ID-RP": ["campaign/ID-RP-s0", "campaign/ID-RP-s1", "campaign/ID-RP-s2"]}),
]
COLORS = {"ID-SP": "#1f77b4", "ID-RP": "#d62728", "random": "#7f7f7f"}


def share(run_dir):
    """Play share over WINDOW, or None when the run has not reached its end."""
    pts = points(run_dir)
    if not pts or pts[-1][0] < WINDOW[1]:
        return None
    return mean(p for u, _, p in pts if WINDOW[0] < u <= WINDOW[1])


def ego_motion(run_dir):
    """(v_fwd, v_θ) easy-set accuracy at the last validation at or before WINDOW's end."""
    path = os.path.join(run_dir, "validation.csv")
    if not os.path.exists(path):
        return None
    best = None
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            if int(row["update"]) <= WINDOW[1]:
                best = (float(row["v_fwd_acc_easy"]), float(row["v_theta_acc_easy"]))
    return best


def bench(path):
    with open(path, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["push_frame"] == "world" and r["push_point"] == "centre"]
    return [(float(r["f_max"]), float(r["play_mean"]), float(r["play_se"])) for r in rows]


def svg(path, runs, random):
    """A log-log figure, written by hand so the venv needs no plotting library for one figure."""
    w, h, left, right, top, bottom = 640, 380, 70, 200, 20, 50
    x0, x1, y0, y1 = math.log10(1.5), math.log10(40), math.log10(0.001), math.log10(1.0)
    px = lambda f: left + (math.log10(f) - x0) / (x1 - x0) * (w - left - right)  # noqa: E731
    py = lambda s: h - bottom - (math.log10(max(s, 0.001)) - y0) / (y1 - y0) * (h - top - bottom)  # noqa: E731
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12">',
           f'<rect width="{w}" height="{h}" fill="white"/>']
    for f in (2, 4, 8, 15, 30):
        out.append(f'<line x1="{px(f):.1f}" y1="{top}" x2="{px(f):.1f}" y2="{h - bottom}" stroke="#eee"/>')
        out.append(f'<text x="{px(f):.1f}" y="{h - bottom + 16}" text-anchor="middle">{f}</text>')
    for s, label in ((0.001, "0.1%"), (0.01, "1%"), (0.1, "10%"), (1.0, "100%")):
        out.append(f'<line x1="{left}" y1="{py(s):.1f}" x2="{w - right}" y2="{py(s):.1f}" stroke="#eee"/>')
        out.append(f'<text x="{left - 6}" y="{py(s) + 4:.1f}" text-anchor="end">{label}</text>')
    out.append(f'<text x="{(left + w - right) / 2}" y="{h - 12}" text-anchor="middle">push scale f_max (N, log)</text>')
    out.append(f'<text transform="translate(16,{(top + h - bottom) / 2}) rotate(-90)" text-anchor="middle">play share, updates 7,200-8,000 (log)</text>')
    out.append(f'<line x1="{left}" y1="{py(0.5):.1f}" x2="{w - right}" y2="{py(0.5):.1f}" stroke="#999" stroke-dasharray="4 3"/>')
    out.append(f'<text x="{w - right + 4}" y="{py(0.5) + 4:.1f}" fill="#666">goal 50%</text>')
    out.append(f'<text x="{w - right + 4}" y="{py(0.611) - 6:.1f}" fill="#666">paper ID-SP 61%</text>')
    out.append(f'<circle cx="{px(30) + 8:.1f}" cy="{py(0.611):.1f}" r="4" fill="none" stroke="#666"/>')
    series = {"random": [(f, m) for f, m, _ in random]}
    for f, m, se in random:
        out.append(f'<line x1="{px(f):.1f}" y1="{py(m - se):.1f}" x2="{px(f):.1f}" y2="{py(m + se):.1f}" stroke="{COLORS["random"]}"/>')
    for variant in ("ID-SP", "ID-RP"):
        pts = [(f, s) for f, v, s in runs if v == variant]
        for f, s in pts:
            out.append(f'<circle cx="{px(f):.1f}" cy="{py(s):.1f}" r="3" fill="{COLORS[variant]}" fill-opacity="0.6"/>')
        means = {}
        for f, s in pts:
            means.setdefault(f, []).append(s)
        series[variant] = sorted((f, mean(ss)) for f, ss in means.items())
    for i, (name, pts) in enumerate(series.items()):
        if pts:
            d = " ".join(f"{px(f):.1f},{py(s):.1f}" for f, s in pts)
            dash = ' stroke-dasharray="2 2"' if name == "random" else ""
            out.append(f'<polyline points="{d}" fill="none" stroke="{COLORS[name]}" stroke-width="2"{dash}/>')
        label = {"random": "random policy, 40 rooms", "ID-SP": "ID-SP (curious)", "ID-RP": "ID-RP (random twin)"}[name]
        y = py(0.02) + 18 * i  # below the goal's and the paper's labels
        out.append(f'<line x1="{w - right + 4}" y1="{y - 4:.1f}" x2="{w - right + 20}" y2="{y - 4:.1f}" stroke="{COLORS[name]}" stroke-width="2"/>')
        out.append(f'<text x="{w - right + 24}" y="{y:.1f}">{label}</text>')
    out.append("</svg>")
    with open(path, "w") as f:
        f.write("\n".join(out) + "\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--results", default="results/cpu")
    ap.add_argument("--svg", help="write the figure here")
    args = ap.parse_args()
    random = bench(os.path.join(args.results, "ladder", "random-bench.csv"))
    runs = []
    print("| f_max (N) | τ_max (N·m) | run | play, 7,200-8,000 | easy v_fwd / v_θ at 8,000 | random policy, 40 rooms |")
    print("| ---: | ---: | --- | ---: | --- | ---: |")
    for f_max, tau_max, variants in SCALES:
        rnd = next((f"{100 * m:.2f} ± {100 * se:.2f}%" for f, m, se in random if f == f_max), "-")
        for variant, dirs in variants.items():
            for d in dirs:
                path = os.path.join(args.results, d)
                s = share(path)
                ego = ego_motion(path)
                if s is not None:
                    runs.append((f_max, variant, s))
                cells = [f"{f_max:g}", f"{tau_max:g}", os.path.basename(d), "not trained to 8,000" if s is None else f"{100 * s:.1f}%",
                         "-" if ego is None else f"{100 * ego[0]:.0f} / {100 * ego[1]:.0f}%", rnd]
                print("| " + " | ".join(cells) + " |")
    if args.svg:
        svg(args.svg, runs, random)
        print(f"\nwrote {args.svg}", file=sys.stderr)


if __name__ == "__main__":
    main()
