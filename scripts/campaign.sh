#!/usr/bin/env bash
# Run (or continue) a campaign of training runs: set up what is missing, then `learner campaign`
# with the environment the processes need (lavapipe on the calling thread, XDG_RUNTIME_DIR).
# The binaries run from a copy (target/campaign-bin), taken under a lock that the running campaign
# holds, so rebuilding the tree cannot touch a running campaign and a second one refuses to start.
# `--status` only reads the run directories: no set-up, no build, no copy.
#
# Usage: scripts/campaign.sh [--plan results/cpu/campaign.toml] [--status] [--minutes M] [--skip-eval]
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
case "${1:-}" in -h|--help) sed -n '2,8p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;; esac
BIN=target/campaign-bin
for arg in "$@"; do
  if [ "$arg" = "--status" ]; then
    for exe in "$BIN/learner" target/release/learner; do
      [ -x "$exe" ] && exec "$exe" campaign "$@"
    done
    echo "campaign.sh: no learner binary yet; run scripts/setup.sh (or the campaign) first" >&2
    exit 2
  fi
done
scripts/setup.sh --quiet --no-python
source scripts/env.sh
mkdir -p "$BIN"
exec 9>"$BIN/.lock"
flock -n 9 || { echo "campaign.sh: a campaign is already running (it holds $BIN/.lock)" >&2; exit 2; }
for b in learner actor bridge; do
  cp -f "target/release/$b" "$BIN/$b.new" && mv -f "$BIN/$b.new" "$BIN/$b"
done
exec "$BIN/learner" campaign "$@"
