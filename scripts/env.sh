# Sourced by the project's scripts: the runtime environment of Playroom processes.
# lavapipe rasterises on the calling thread: fastest at 64x64 and sane with 16 processes (crates.md).
export LP_NUM_THREADS="${LP_NUM_THREADS:-0}"
# Mesa's WSI complains on every start without a runtime dir; give it a private one.
if [ -z "${XDG_RUNTIME_DIR:-}" ] || [ ! -d "${XDG_RUNTIME_DIR}" ]; then
  export XDG_RUNTIME_DIR="/tmp/playroom-xdg-$(id -u)"
  mkdir -p "$XDG_RUNTIME_DIR" && chmod 700 "$XDG_RUNTIME_DIR"
fi
# One libtorch thread per process unless a config says otherwise (the binaries set it from the config).
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"
