#!/usr/bin/env bash
# Playroom's front door: `./launch.sh --actors 16` sets up what is missing and trains. See deploy/launch.sh.
exec "$(dirname "${BASH_SOURCE[0]}")/deploy/launch.sh" "$@"
