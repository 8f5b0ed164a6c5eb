#!/usr/bin/env bash
# Start one learner and N actor processes on this machine, supervise them, stop them cleanly.
set -euo pipefail

usage() {
  cat <<'USAGE'
Usage: ./launch.sh [--actors N] [--config FILE] [--run-dir DIR] [--updates U] [--resume | --fresh] [--no-watch] [--set K=V]...
       ./launch.sh --actors N --total-actors T --listen [ENDPOINT]          (learner host)
       ./launch.sh --actors N --total-actors T --first-actor K --connect ENDPOINT   (actor host)

Train a Playroom agent: one learner process and N actor processes (one playroom each) that talk over
iceoryx2 shared memory. Sets up what is missing first (scripts/setup.sh: packages, .venv, build).
Actors on other hosts reach the learner through a zenoh bridge on each host (deploy/README.md).

Options:
  --actors N       actor processes to start on this host (default: training.actors of the config,
                   16 in cpu/paper); also the run's total unless --total-actors is given
  --total-actors T actors of the whole run across hosts (training.actors; every host says the same)
  --first-actor K  this host's actors take ids K..K+N-1 (default 0); hosts take disjoint ranges
  --listen [E]     learner host: also open a zenoh endpoint for actor hosts (default
                   network.listen of the config: tcp/127.0.0.1:7447, loopback only)
  --connect E      actor host: start no learner; carry this host's actors to the learner host at E,
                   e.g. tcp/10.0.0.5:7447 (repeatable)
  --config FILE    profile to train (default: configs/cpu.toml)
  --run-dir DIR    where the resolved config, metrics, checkpoints and logs go
                   (default: runs/<profile>-<variant>)
  --updates U      stop after U learner updates (default: run until Ctrl-C)
  --resume         continue from the newest checkpoint in the run directory (its config must
                   match, except --updates, threads, devices and evaluation settings)
  --fresh          start over in a run directory that already holds a run: move it aside to
                   <run-dir>.replaced-<UTC time> (nothing is deleted). A directory that holds a
                   run (metrics rows or checkpoints) is refused without --resume or --fresh
  --no-watch       start no live page (by default the run is shown at http://127.0.0.1:8787;
                   [watch] in the config; another address needs a token in PLAYROOM_WATCH_TOKEN)
  --set K=V        override one config value, e.g. --set model.variant=ID-RP (repeatable)
  -h, --help       this text

Every host of a run must use the same profile and --set values; an actor host whose config does not
match the learner host's is told which fields differ and stops.

While it runs, one status line shows updates, env steps/s, play-state frequency and actors alive.
An actor that dies is restarted, unless it died 5 times in a row within 30 s of starting (then it
is named with its log; if every actor is, the run stops). Ctrl-C or SIGTERM stops every process and
removes their shared-memory segments; if the launcher is killed outright, its processes stop too.
The live page shows every actor's camera and a plan of its room, the self-model's maps of a chosen
actor, the curves and the processes; it is read-only, and killing it does not disturb training.
Logs: <run-dir>/logs/{learner,actor-K,watch}.log.
USAGE
}

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

ACTORS=""
CONFIG="configs/cpu.toml"
RUN_DIR=""
UPDATES=""
RESUME=()
FRESH=()
NO_WATCH=()
SETS=()
TOTAL=""
FIRST=""
LISTEN=()
CONNECT=()
while [ $# -gt 0 ]; do
  case "$1" in
    --actors) ACTORS="${2:?--actors needs a number}"; shift 2 ;;
    --config) CONFIG="${2:?--config needs a file}"; shift 2 ;;
    --run-dir) RUN_DIR="${2:?--run-dir needs a directory}"; shift 2 ;;
    --updates) UPDATES="${2:?--updates needs a number}"; shift 2 ;;
    --resume) RESUME=(--resume); shift ;;
    --fresh) FRESH=(--fresh); shift ;;
    --no-watch) NO_WATCH=(--no-watch); shift ;;
    --total-actors) TOTAL="${2:?--total-actors needs a number}"; shift 2 ;;
    --first-actor) FIRST="${2:?--first-actor needs a number}"; shift 2 ;;
    --listen)
      LISTEN=(--listen); shift
      if [ $# -gt 0 ] && [[ "$1" != --* ]]; then LISTEN+=("$1"); shift; fi ;;
    --connect) CONNECT+=(--connect "${2:?--connect needs an endpoint such as tcp/10.0.0.5:7447}"); shift 2 ;;
    --set) SETS+=(--set "${2:?--set needs section.key=value}"); shift 2 ;;
    -h|--help) usage; exit 0 ;;
    *) echo "launch.sh: unknown option '$1' (try --help)" >&2; exit 2 ;;
  esac
done
if [ -n "$ACTORS" ] && ! [[ "$ACTORS" =~ ^[0-9]+$ ]]; then
  echo "launch.sh: --actors must be a whole number, got '$ACTORS'" >&2; exit 2
fi
if [ "$ACTORS" = 0 ] && [ ${#LISTEN[@]} -eq 0 ]; then
  echo "launch.sh: --actors 0 only makes sense on a learner host (--listen)" >&2; exit 2
fi
if [ -n "$TOTAL" ] && ! [[ "$TOTAL" =~ ^[1-9][0-9]*$ ]]; then
  echo "launch.sh: --total-actors must be a positive integer, got '$TOTAL'" >&2; exit 2
fi
if [ -n "$FIRST" ] && ! [[ "$FIRST" =~ ^[0-9]+$ ]]; then
  echo "launch.sh: --first-actor must be a whole number, got '$FIRST'" >&2; exit 2
fi
if [ ${#LISTEN[@]} -gt 0 ] && [ ${#CONNECT[@]} -gt 0 ]; then
  echo "launch.sh: --listen (learner host) and --connect (actor host) exclude each other" >&2; exit 2
fi
if [ ${#RESUME[@]} -gt 0 ] && [ ${#FRESH[@]} -gt 0 ]; then
  echo "launch.sh: --resume (continue the run) and --fresh (start over) exclude each other" >&2; exit 2
fi
if [ -n "$UPDATES" ] && ! [[ "$UPDATES" =~ ^[1-9][0-9]*$ ]]; then
  echo "launch.sh: --updates must be a positive integer, got '$UPDATES'" >&2; exit 2
fi
[ -f "$CONFIG" ] || { echo "launch.sh: --config: no such file '$CONFIG'" >&2; exit 2; }

scripts/setup.sh --quiet
source scripts/env.sh
BIN="$ROOT/target/release"

HOST=()
if [ -n "$TOTAL" ]; then
  SETS+=(--set "training.actors=$TOTAL")
  [ -n "$ACTORS" ] && HOST+=(--local-actors "$ACTORS")
elif [ -n "$ACTORS" ]; then
  if [ ${#CONNECT[@]} -gt 0 ]; then
    HOST+=(--local-actors "$ACTORS")   # the total is the profile's training.actors
  else
    SETS+=(--set "training.actors=$ACTORS")
    [ "$ACTORS" = 0 ] && { echo "launch.sh: a learner host with --actors 0 needs --total-actors" >&2; exit 2; }
  fi
fi
[ -n "$FIRST" ] && HOST+=(--first-actor "$FIRST")
[ -n "$UPDATES" ] && SETS+=(--set "training.max_updates=$UPDATES")
exec "$BIN/learner" launch --config "$CONFIG" ${RUN_DIR:+--run-dir "$RUN_DIR"} "${RESUME[@]}" "${FRESH[@]}" "${NO_WATCH[@]}" "${HOST[@]}" "${LISTEN[@]}" "${CONNECT[@]}" "${SETS[@]}"
