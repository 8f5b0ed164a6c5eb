#!/usr/bin/env bash
# Run the whole test suite: set up what is missing (scripts/setup.sh), check the format
# (cargo fmt) and the lints (cargo clippy -D warnings), then test every crate of the workspace in
# release mode (the same build the binaries use, so nothing is compiled twice), then the tests
# that need root when run as root, then the Python module's tests (pytest, shared/gym/tests).
# Set-up here includes headless Chromium, in which a test opens the live page.
# Extra arguments go to `cargo test`, e.g. `scripts/test.sh -p playroom-protocol config` (then the
# Python tests are left out: run them with `.venv/bin/python -m pytest shared/gym/tests`).
# The last line sums every test binary's result ("N passed, M failed"), since cargo's own last
# line belongs to the (empty) doc tests.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
scripts/setup.sh --browser
source scripts/env.sh
echo "==> cargo test --release --workspace $*"
log="$(mktemp)"
trap 'rm -f "$log"' EXIT
status=0
format=ok
lints=ok
if [ "$#" = 0 ]; then
  # One format (rustfmt.toml): a tree cargo fmt would rewrite fails the suite, after the tests run.
  echo "==> cargo fmt --all --check"
  if ! cargo fmt --version >/dev/null 2>&1; then
    echo "test.sh: rustfmt is not installed (rustup component add rustfmt)" >&2; format=missing; status=1
  elif ! differ="$(cargo fmt --all -- --check -l 2>&1)"; then
    echo "test.sh: these files differ from rustfmt's output (run cargo fmt --all):" >&2
    echo "$differ" | sed 's/^/  /' >&2; format=differs; status=1
  fi
  # Lints as errors, every crate and target (a check of the dependencies of its own: a few minutes
  # on a cold machine).
  echo "==> cargo clippy --release --workspace --all-targets -- -D warnings"
  if ! cargo clippy --version >/dev/null 2>&1; then
    echo "test.sh: clippy is not installed (rustup component add clippy)" >&2; lints=missing; status=1
  elif ! cargo clippy --release --workspace --all-targets --quiet -- -D warnings; then
    lints=fail; status=1
  fi
fi
cargo test --release --workspace "$@" 2>&1 | tee "$log" || status=$?
if [ "$#" = 0 ] && [ "$(id -u)" = 0 ]; then
  # The tests marked #[ignore = "needs root: ..."] (network namespaces, private mounts); as root
  # they run here, elsewhere `sudo scripts/netns_test.sh` runs the multi-host one.
  echo "==> cargo test --release -p playroom-tests -- --ignored (root)"
  cargo test --release -p playroom-tests --test integration -- --ignored 2>&1 | tee -a "$log" || status=$?
fi
if [ "$#" = 0 ]; then
  echo "==> pytest shared/gym/tests"
  .venv/bin/python -m pytest -q -p no:cacheprovider shared/gym/tests 2>&1 | tee -a "$log" || status=$?
fi
# cargo's "test result: ok. N passed; M failed" lines and pytest's "N passed, M failed, K errors in
# ..." line (an error, e.g. a test that cannot be collected, counts as a failure).
awk '/^test result:/ || / passed| failed| error/ && / in [0-9.]+s/ { for (i = 1; i <= NF; i++) { if ($(i+1) ~ /^passed/) p += $i; if ($(i+1) ~ /^(failed|errors?)/) f += $i } }
     END { printf "%d passed, %d failed\n", p, f }' "$log"
[ "$format" = ok ] || echo "format check: $format"
[ "$lints" = ok ] || echo "clippy: $lints"
exit "$status"
