#!/usr/bin/env python3
"""Play frequency per shape over training (the supplement's "object frequency breakdown").

For a run trained with `playroom.fixed_shape_per_actor = true`, actor i plays with shape i mod 16
in every scene, so its play share is that shape's. Each actor logs, every 1,000 of its steps, how
many of them were play states and the policy version it acted with (`policy decisions by state:`
lines of logs/actor-N.log); this sums them per shape into windows of --window updates.

Writes the table as CSV (--csv, default RUN/play-by-shape.csv), a 16-panel SVG (--svg, default
RUN/play-by-shape.svg) and prints, per shape, the share over the whole run and the last tenth.

Usage: scripts/play_by_shape.py RUN_DIR [--window 1000] [--csv PATH] [--svg PATH]
"""

import argparse
import csv
import glob
import os
import re
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def shape_names():
    """The shape names in shape-id order, read from their owner (protocol's SHAPE_NAMES)."""
    with open(os.path.join(ROOT, "shared", "protocol", "src", "ground_truth.rs")) as f:
        body = re.search(r"SHAPE_NAMES: \[&str; 16\] = \[(.*?)\];", f.read(), re.S).group(1)
    return re.findall(r'"([^"]+)"', body)


SHAPES = shape_names()
# The decisions line counts, per 1,000 of an actor's steps, the steps in each kind of state.
LINE = re.compile(r"policy decisions by state:.* id=(\d+) policy_version=(\d+) play_n=(\d+) .*?view_n=(\d+) .*?none_n=(\d+) ")


def read(run_dir, window):
    """{(shape, window_start): [play_steps, steps]} from every actor's log."""
    cells = {}
    logs = glob.glob(os.path.join(run_dir, "logs", "actor-*.log"))
    if not logs:
        sys.exit(f"play_by_shape: no actor logs in {run_dir}/logs")
    for path in logs:
        with open(path, errors="replace") as f:
            for line in f:
                m = LINE.search(line)
                if m:
                    actor, version, play, view, none = map(int, m.groups())
                    steps = play + view + none
                    cell = cells.setdefault((actor % 16, version // window * window), [0, 0])
                    cell[0] += play
                    cell[1] += steps
    return cells


def svg(path, rows, windows, title):
    """4 x 4 panels, one per shape: play share (0-100%) against updates."""
    pw, ph, pad = 200, 120, 34
    w, h = 4 * pw + pad, 4 * ph + 2 * pad
    top = max(windows) + (windows[1] - windows[0] if len(windows) > 1 else 1)
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="11">',
           f'<rect width="{w}" height="{h}" fill="white"/>',
           f'<text x="{w / 2}" y="18" text-anchor="middle" font-size="14">{title}</text>']
    for s, name in enumerate(SHAPES):
        x0, y0 = pad + (s % 4) * pw, 2 * pad + (s // 4) * ph
        iw, ih = pw - 24, ph - 36
        out.append(f'<rect x="{x0}" y="{y0}" width="{iw}" height="{ih}" fill="none" stroke="#999"/>')
        out.append(f'<text x="{x0 + 4}" y="{y0 + 12}">{name}</text>')
        for frac in (0.5,):
            y = y0 + ih * (1 - frac)
            out.append(f'<line x1="{x0}" x2="{x0 + iw}" y1="{y}" y2="{y}" stroke="#ddd"/>')
        pts = [(x0 + iw * (wnd + (windows[1] - windows[0] if len(windows) > 1 else 1) / 2) / top, y0 + ih * (1 - share))
               for wnd, share in rows.get(s, [])]
        if pts:
            out.append('<polyline fill="none" stroke="#1f77b4" stroke-width="1.5" points="' +
                       " ".join(f"{x:.1f},{y:.1f}" for x, y in pts) + '"/>')
        if s // 4 == 3:
            out.append(f'<text x="{x0 + iw}" y="{y0 + ih + 12}" text-anchor="end">{top} updates</text>')
        if s % 4 == 0:
            out.append(f'<text x="{x0 - 4}" y="{y0 + 4}" text-anchor="end">100%</text>')
            out.append(f'<text x="{x0 - 4}" y="{y0 + ih}" text-anchor="end">0</text>')
    out.append("</svg>")
    with open(path, "w") as f:
        f.write("\n".join(out) + "\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir")
    ap.add_argument("--window", type=int, default=1000, help="updates per window")
    ap.add_argument("--csv")
    ap.add_argument("--svg")
    args = ap.parse_args()
    cells = read(args.run_dir, args.window)
    if not cells:
        sys.exit(f"play_by_shape: no `policy decisions by state` lines in {args.run_dir}/logs (a random-policy run logs none)")
    windows = sorted({w for _, w in cells})
    rows = {s: [(w, cells[(s, w)][0] / cells[(s, w)][1]) for w in windows if (s, w) in cells and cells[(s, w)][1]]
            for s in range(16)}
    csv_path = args.csv or os.path.join(args.run_dir, "play-by-shape.csv")
    with open(csv_path, "w", newline="") as f:
        out = csv.writer(f)
        out.writerow(["shape", "shape_id", "from_update", "to_update", "play_steps", "steps", "play_share"])
        for s in range(16):
            for w in windows:
                if (s, w) in cells:
                    play, steps = cells[(s, w)]
                    out.writerow([SHAPES[s], s, w, w + args.window, play, steps, f"{play / steps:.4f}" if steps else ""])
    svg(args.svg or os.path.join(args.run_dir, "play-by-shape.svg"), rows, windows,
        f"Play share per shape, {os.path.basename(os.path.normpath(args.run_dir))}")
    last = [w for w in windows if w >= windows[-1] - (windows[-1] - windows[0]) // 10] if windows else []
    print(f"{'shape':<18} {'whole run':>10} {'last tenth':>11}")
    def share_of(s, ws):
        play, steps = (sum(cells.get((s, w), [0, 0])[k] for w in ws) for k in (0, 1))
        return play / steps if steps else None

    for s in sorted(range(16), key=lambda s: -(share_of(s, last) or 0.0)):
        whole, tail = share_of(s, windows), share_of(s, last)
        pct = lambda v: "-" if v is None else f"{v:.1%}"  # noqa: E731
        print(f"{SHAPES[s]:<18} {pct(whole):>10} {pct(tail):>11}")
    print(f"wrote {csv_path}", file=sys.stderr)


if __name__ == "__main__":
    main()
