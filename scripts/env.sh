# Sourced by the project's scripts: the runtime environment of Playroom processes.
# lavapipe rasterises on the calling thread: fastest at 64x64 (0.16 vs 0.27 ms/frame), sane in 16 processes.
export LP_NUM_THREADS="${LP_NUM_THREADS:-0}"
# Mesa's WSI complains on every start without a runtime dir; give it a private one.
if [ -z "${XDG_RUNTIME_DIR:-}" ] || [ ! -d "${XDG_RUNTIME_DIR}" ]; then
  export XDG_RUNTIME_DIR="/tmp/playroom-xdg-$(id -u)"
  mkdir -p "$XDG_RUNTIME_DIR" && chmod 700 "$XDG_RUNTIME_DIR"
fi
# One libtorch thread per process unless a config says otherwise (the binaries set it from the config).
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"
# Transparent huge pages for the malloc heap (glibc >= 2.35). The kernel's THP mode here is
# `madvise`, so without this the heap of every process (libtorch's tensors, lavapipe's frames) is
# in 4 KiB pages, and 17 processes taking turns on two cores keep missing the TLB. Measured on
# 2026-12-21 (notes/performance.md), four pairs alternated: a 16-actor launch's actors
# spent 0.91x the CPU per step (6.36 against 6.99 ms), one `actor bench` alone 0.95x.
case "${GLIBC_TUNABLES:-}" in
  *glibc.malloc.hugetlb=*) ;;
  "") export GLIBC_TUNABLES="glibc.malloc.hugetlb=1" ;;
  *) export GLIBC_TUNABLES="$GLIBC_TUNABLES:glibc.malloc.hugetlb=1" ;;
esac
