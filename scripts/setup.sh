#!/usr/bin/env bash
# Set up everything Playroom needs on a fresh machine, idempotently:
#   1. Debian packages for rendering on CPU (lavapipe) — skipped when present;
#   2. a project-local Python venv (.venv) with torch==2.15.0, the libtorch that tch 0.27 links;
#   3. a release build of the workspace, whose binaries find libtorch through an rpath;
#   4. the Python module `playroom` (Gymnasium environments, shared/gym) built by maturin into .venv.
# Safe to rerun; prints nothing but a line per step when there is nothing to do.
# Options: --no-build (steps 1-2 only), --no-python (no step 4: the launcher and the campaign need
# only the binaries), --quiet (no step lines), --browser (also headless Chromium, which only the
# tests need: they open the live page in a real browser; scripts/test.sh passes it).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

BUILD=1
PYTHON=1
QUIET=0
BROWSER=0
for arg in "$@"; do
  case "$arg" in
    --no-build) BUILD=0 ;;
    --no-python) PYTHON=0 ;;
    --quiet) QUIET=1 ;;
    --browser) BROWSER=1 ;;
    -h|--help) sed -n '2,10p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "setup.sh: unknown option '$arg' (try --help)" >&2; exit 2 ;;
  esac
done

STEP="start"
trap 'echo "setup.sh: step \"$STEP\" failed (exit $?); see the messages above" >&2' ERR
step() { STEP="$1"; [ "$QUIET" = 1 ] || echo "==> $1"; }

TORCH_VERSION="2.15.0"
# gymnasium, maturin and pytest: the Python module `playroom` (step 4) and its tests.
PY_PACKAGES=("torch==$TORCH_VERSION" "numpy" "safetensors" "gymnasium==1.4.0" "maturin==1.16.0" "pytest==9.2.0")
VENV="$ROOT/.venv"
STAMP="$VENV/.playroom-python-ok"

# --- 1. Debian packages ---------------------------------------------------------------------------
# fonts-dejavu-core: the TrueType font `learner plot` draws its text with (plotters ab_glyph, no fontconfig).
# libegl-mesa0 + libgl1-mesa-dri: llvmpipe through EGL, for `playroom.render_backend = "gl"` and the
# test that it draws what lavapipe draws (the machines' image has them; listed so a bare one gets them).
DEB_PACKAGES=(mesa-vulkan-drivers libvulkan1 libegl-mesa0 libgl1-mesa-dri fonts-dejavu-core)
# Only the tests need these: Chromium opens the live page, openssl makes the TLS test's certificates,
# iproute2 builds the network-namespace test's hosts.
if [ "$BROWSER" = 1 ]; then DEB_PACKAGES+=(chromium openssl iproute2); fi
missing=()
for p in "${DEB_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  step "installing Debian packages: ${missing[*]}"
  SUDO=""
  [ "$(id -u)" = 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
else
  step "Debian packages present (${DEB_PACKAGES[*]})"
fi

# Refuse a step that cannot fit before it starts, naming what it needs: half-way, pip's and cargo's
# "No space left on device" leaves a half-made venv or target behind and names neither.
need_space() {
  local need_gb="$1" what="$2" free_gb mount
  read -r free_gb mount < <(df -Pk "$ROOT" | awk 'NR == 2 { print int($4 / 1048576), $6 }')
  if [ "$free_gb" -lt "$need_gb" ]; then
    echo "setup.sh: $what needs about $need_gb GB free on $mount, which has $free_gb GB; free some space and run it again" >&2
    exit 1
  fi
}

# --- 2. Python venv with torch ---------------------------------------------------------------------
if [ ! -f "$STAMP" ] || [ "$(cat "$STAMP")" != "${PY_PACKAGES[*]}" ]; then
  # The venv holds 5.4 GB once made (torch 1.2, its CUDA libraries 3.0, triton 1.0: PyPI has no
  # CPU-only torch and download.pytorch.org is not reachable here), and pip keeps the wheels it
  # downloaded (about 3 GB) in a temporary directory until it has installed them all; with no
  # cache, as nothing here reinstalls them, they do not stay.
  [ -x "$VENV/bin/python" ] || need_space 9 "the Python venv (torch==$TORCH_VERSION and its CUDA libraries)"
  step "creating .venv with ${PY_PACKAGES[*]} (about 5.5 GB, 1-2 minutes)"
  [ -x "$VENV/bin/python" ] || python3 -m venv "$VENV"
  "$VENV/bin/pip" install --quiet --disable-pip-version-check --no-cache-dir "${PY_PACKAGES[@]}"
  "$VENV/bin/python" - "$TORCH_VERSION" <<'PY'
import sys, torch
want = sys.argv[1]
got = torch.__version__.split("+")[0]
if got != want:
    sys.exit(f"torch {torch.__version__} installed, but tch 0.27 needs exactly {want}")
PY
  echo "${PY_PACKAGES[*]}" > "$STAMP"
else
  step "Python venv present (.venv: ${PY_PACKAGES[*]})"
fi
# .cargo/config.toml points LIBTORCH at this link, so plain cargo commands work after set-up.
TORCH_DIR="$(echo "$VENV"/lib/python3*/site-packages/torch)"
[ -d "$TORCH_DIR/lib" ] || { STEP="locating libtorch"; echo "setup.sh: no torch/lib under $VENV" >&2; false; }
[ "$(readlink "$VENV/libtorch" 2>/dev/null)" = "$TORCH_DIR" ] || ln -sfn "$TORCH_DIR" "$VENV/libtorch"

# --- 3. Release build ------------------------------------------------------------------------------
# The variables cargo sets for a running test or `cargo run` (the tests run launch.sh, and so this
# build) must not reach it: cargo keeps the environment a build script read in its fingerprint
# (ring's reads CARGO_MANIFEST_DIR), so a build started from a test left the user's next plain
# build rebuilding ring, rustls, zenoh and the bridge, two minutes after every test run.
for var in $(compgen -e); do
  case "$var" in
    CARGO_MANIFEST_*|CARGO_PKG_*|CARGO_CRATE_NAME|CARGO_BIN_NAME|CARGO_PRIMARY_PACKAGE|CARGO_TARGET_TMPDIR|OUT_DIR) unset "$var" ;;
  esac
done
if [ "$BUILD" = 1 ]; then
  # A fresh clone's target/ holds about 4 GB after scripts/test.sh; the binaries alone, less.
  [ -d "$ROOT/target/release" ] || need_space 4 "the first release build"
  step "building the workspace (release; the first build takes about 10 minutes on 2 cores)"
  if [ "$QUIET" = 1 ]; then
    # Quiet (launch.sh) still says so when the build has real work (a first build, or a rebuild
    # after changes); a no-op build says nothing. Cargo runs in the foreground, so Ctrl-C stops it;
    # the notice's sleep holds no output open, so callers reading to the end do not wait for it.
    { sleep 3 </dev/null >/dev/null 2>&1; echo "==> building the workspace (release; the first build takes about 10 minutes on 2 cores)"; } &
    notice=$!
    built=0
    cargo build --release --workspace --bins --quiet || built=$?
    kill "$notice" 2>/dev/null || true
    wait "$notice" 2>/dev/null || true
    (exit "$built")
  else
    cargo build --release --workspace --bins --quiet
  fi
fi

# --- 4. The Python module --------------------------------------------------------------------------
# An editable install: the Python sources stay in shared/gym/python, the extension is built by
# cargo into target/ (building the one crate resolves the room's dependencies' features apart from
# the workspace's, so a first build of it compiles rapier3d and wgpu once more, ~5 minutes).
if [ "$BUILD" = 1 ] && [ "$PYTHON" = 1 ]; then
  step "building the Python module playroom into .venv (maturin develop)"
  # maturin reports progress on stderr even when quiet: shown only if it fails.
  built="$(VIRTUAL_ENV="$VENV" "$VENV/bin/maturin" develop --release --quiet -m "$ROOT/shared/gym/Cargo.toml" 2>&1)" || { echo "$built" >&2; false; }
fi
trap - ERR
