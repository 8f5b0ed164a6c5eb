#!/usr/bin/env bash
# Run the multi-host test by hand (it needs root for network namespaces and private /dev/shm mounts):
# a learner "host" and two actor "hosts" in their own network namespaces, training across zenoh.
#   sudo scripts/netns_test.sh
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
[ "$(id -u)" = 0 ] || { echo "netns_test.sh: run as root (sudo scripts/netns_test.sh)" >&2; exit 2; }
scripts/setup.sh --quiet --no-python
source scripts/env.sh
cargo test --release -p playroom-tests --test integration network -- --include-ignored --nocapture
