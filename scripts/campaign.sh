#!/usr/bin/env bash
# Run (or continue) a campaign of training runs: set up what is missing, then `learner campaign`
# with the environment the processes need (lavapipe on the calling thread, XDG_RUNTIME_DIR).
# The binaries run from a copy (target/campaign-bin), so rebuilding the tree cannot touch a
# campaign that is running: every step starts a binary anew.
#
# Usage: scripts/campaign.sh [--plan results/cpu/campaign.toml] [--status] [--minutes M] [--skip-eval]
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
case "${1:-}" in -h|--help) sed -n '2,5p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;; esac
scripts/setup.sh --quiet
source scripts/env.sh
BIN=target/campaign-bin
mkdir -p "$BIN"
for b in learner actor bridge; do
  cp -f "target/release/$b" "$BIN/$b.new" && mv -f "$BIN/$b.new" "$BIN/$b"
done
exec "$BIN/learner" campaign "$@"
