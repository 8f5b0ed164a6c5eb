"""The README's examples run as a reader would run them, and print a play share."""

import re
import subprocess
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def run(*args):
    out = subprocess.run([sys.executable, *map(str, args)], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    return out.stdout


def share(line):
    m = re.search(r"(\d+(?:\.\d+)?)% of (\d+) steps in a play state", line)
    assert m, line
    return float(m.group(1)), int(m.group(2))


def test_the_random_agent_prints_its_play_share():
    pct, steps = share(run(EXAMPLES / "random_agent.py").splitlines()[-1])
    assert steps == 20000 and 0.0 <= pct <= 100.0


def test_the_rnd_example_trains_and_prints_its_play_share():
    out = run(EXAMPLES / "rnd.py", "--steps", "256", "--envs", "2", "--rollout", "8").splitlines()
    pct, steps = share(out[-1])
    assert steps == 256 and 0.0 <= pct <= 100.0
    assert re.search(r"rnd loss \d", out[-2]), out
