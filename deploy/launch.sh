#!/usr/bin/env bash
# Start one learner and N actor processes on this machine, supervise them, stop them cleanly.
set -euo pipefail

usage() {
  cat <<'USAGE'
Usage: ./launch.sh [--actors N] [--config FILE] [--run-dir DIR] [--updates U] [--resume] [--set K=V]...

Train a Playroom agent: one learner process and N actor processes (one playroom each) that talk over
iceoryx2 shared memory. Sets up what is missing first (scripts/setup.sh: packages, .venv, build).

Options:
  --actors N       actor processes to start (default: training.actors of the config, 16 in cpu/paper)
  --config FILE    profile to train (default: configs/cpu.toml)
  --run-dir DIR    where the resolved config, metrics, checkpoints and logs go
                   (default: runs/<profile>-<variant>)
  --updates U      stop after U learner updates (default: run until Ctrl-C)
  --resume         continue from the newest checkpoint in the run directory
  --set K=V        override one config value, e.g. --set model.variant=ID-RP (repeatable)
  -h, --help       this text

While it runs, one status line shows updates, env steps/s, play-state frequency and actors alive.
An actor that dies is restarted; Ctrl-C or SIGTERM stops every process and removes their
shared-memory segments. Logs: <run-dir>/logs/{learner,actor-K}.log.
USAGE
}

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

ACTORS=""
CONFIG="configs/cpu.toml"
RUN_DIR=""
UPDATES=""
RESUME=()
SETS=()
while [ $# -gt 0 ]; do
  case "$1" in
    --actors) ACTORS="${2:?--actors needs a number}"; shift 2 ;;
    --config) CONFIG="${2:?--config needs a file}"; shift 2 ;;
    --run-dir) RUN_DIR="${2:?--run-dir needs a directory}"; shift 2 ;;
    --updates) UPDATES="${2:?--updates needs a number}"; shift 2 ;;
    --resume) RESUME=(--resume); shift ;;
    --set) SETS+=(--set "${2:?--set needs section.key=value}"); shift 2 ;;
    -h|--help) usage; exit 0 ;;
    *) echo "launch.sh: unknown option '$1' (try --help)" >&2; exit 2 ;;
  esac
done
if [ -n "$ACTORS" ] && ! [[ "$ACTORS" =~ ^[1-9][0-9]*$ ]]; then
  echo "launch.sh: --actors must be a positive integer, got '$ACTORS'" >&2; exit 2
fi
if [ -n "$UPDATES" ] && ! [[ "$UPDATES" =~ ^[1-9][0-9]*$ ]]; then
  echo "launch.sh: --updates must be a positive integer, got '$UPDATES'" >&2; exit 2
fi
[ -f "$CONFIG" ] || { echo "launch.sh: --config: no such file '$CONFIG'" >&2; exit 2; }

scripts/setup.sh --quiet
source scripts/env.sh
BIN="$ROOT/target/release"

[ -n "$ACTORS" ] && SETS+=(--set "training.actors=$ACTORS")
[ -n "$UPDATES" ] && SETS+=(--set "training.max_updates=$UPDATES")
exec "$BIN/learner" launch --config "$CONFIG" ${RUN_DIR:+--run-dir "$RUN_DIR"} "${RESUME[@]}" "${SETS[@]}"
