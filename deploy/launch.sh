#!/usr/bin/env bash
# Start one learner and N actor processes on this machine, supervise them, stop them cleanly.
#
# This script only sets up: it installs what is missing (scripts/setup.sh: packages, .venv, build)
# and hands every flag to `learner launch`, whose clap definition owns them all
# (learner/src/launch/args.rs; `./launch.sh --help` prints them). Paths are relative to the
# repository's root, wherever it is called from.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
BIN="$ROOT/target/release"

# The profile is --config's alone (default configs/cpu.toml), as it always was for launch.sh; the
# variable only chooses the default of the binaries run by hand.
unset PLAYROOM_CONFIG
# Help needs no set-up once the binaries are built.
for arg in "$@"; do
  case "$arg" in
    -h|--help) [ -x "$BIN/learner" ] && exec "$BIN/learner" launch --help ;;
  esac
done

scripts/setup.sh --quiet --no-python
source scripts/env.sh
exec "$BIN/learner" launch "$@"
