#!/usr/bin/env bash
# Run (or continue) a campaign of training runs: set up what is missing, then `learner campaign`
# with the environment the processes need (lavapipe on the calling thread, XDG_RUNTIME_DIR).
#
# Usage: scripts/campaign.sh [--plan results/cpu/campaign.toml] [--status] [--minutes M] [--skip-eval]
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
case "${1:-}" in -h|--help) sed -n '2,5p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;; esac
scripts/setup.sh --quiet
source scripts/env.sh
exec target/release/learner campaign "$@"
