#!/usr/bin/env bash
# Run the whole test suite: set up what is missing (scripts/setup.sh), then test every crate of the
# workspace in release mode (the same build the binaries use, so nothing is compiled twice).
# Extra arguments go to `cargo test`, e.g. `scripts/test.sh -p playroom-shared config`.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
scripts/setup.sh
source scripts/env.sh
echo "==> cargo test --release --workspace $*"
cargo test --release --workspace "$@"
