#!/usr/bin/env bash
# Benchmarks side by side, each figure with its baseline measured in the same run:
#   1. the playroom and the full actor step, stage by stage (cpu and paper profiles, one thread), and
#      on the cpu profile that step on a last-level cache flushed every turn (--cold);
#   2. transport: iceoryx2 against a Unix socket with bincode and one memcpy; weights to 16 actors;
#   3. the learner update against PyTorch on the same network, inputs and thread count;
#   4. scaling: 1, 2, 4, 8, 16 actors with the learner (`learner launch`), and memory at 16; the
#      parts of pipeline_efficiency_16 measured again just before and just after the 16-actor run;
#   5. pipeline: pipeline_efficiency_16 with its parts timed inside a 16-actor run, which is paused
#      between its windows (scripts/bench_pipeline.py);
#   6. bridge: a slice delivered through two zenoh bridges (loopback TCP) against local iceoryx2;
#   7. renderer: the pipeline with lavapipe (`vulkan`, the default) and with wgpu's GL backend on
#      the same llvmpipe rasteriser, alternated vulkan, gl, gl, vulkan against the host's drift.
# Writes bench/report.md (a table) and bench/report.json (one flat object of numbers).
# Benchmarks print and compare; no test asserts a time. The machine should be otherwise idle.
#
# Usage: scripts/bench.sh [--quick] [--scale-seconds S] [--only actor,transport,models,scaling,pipeline,bridge,renderer,gym]
#   --quick            fewer repetitions and 30 s scaling runs (a smoke run of the script itself)
#   --scale-seconds S  length of each scaling run (default 75; the first 25 s are warm-up)
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

SCALE_S=75
QUICK=0
ONLY="actor,transport,models,scaling,pipeline,bridge,renderer,gym"
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) QUICK=1; SCALE_S=30; shift ;;
    --scale-seconds) SCALE_S="$2"; shift 2 ;;
    --only) ONLY="$2"; shift 2 ;;
    -h|--help) sed -n '2,18p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "bench.sh: unknown option '$1' (try --help)" >&2; exit 2 ;;
  esac
done
[[ "$SCALE_S" =~ ^[0-9]+$ ]] && [ "$SCALE_S" -ge 20 ] || { echo "bench.sh: --scale-seconds must be a whole number >= 20" >&2; exit 2; }
want() { [[ ",$ONLY," == *",$1,"* ]]; }

scripts/setup.sh --quiet --no-python
source scripts/env.sh
echo "==> building the benchmarks (release)"
cargo build --release --workspace --bins --quiet
cargo build --release -p playroom-model -p playroom-bridge --examples --quiet
BIN=target/release
OUT=bench
mkdir -p "$OUT/raw"
STEPS=2000; ACTOR_STEPS=300; MESSAGES=2000; UPDATES=5
# Which invocation wrote each section (bench/raw/<section>.run): figures that combine sections,
# like pipeline_efficiency_16, are computed only from sections of one invocation.
RUN_ID="$(date -u +%Y%m%dT%H%M%SZ)-$$"
stamp() { echo "$RUN_ID" > "$OUT/raw/$1.run"; }
if [ "$QUICK" = 1 ]; then STEPS=300; ACTOR_STEPS=60; MESSAGES=300; UPDATES=2; fi

if want actor; then
  for profile in cpu paper; do
    echo "==> actor: playroom and full step, $profile profile"
    # --cold (cpu only): the same step on a last-level cache flushed every turn, what a turn of 16
    # actors and a learner on two cores finds; the pipeline section's in-run ratio is read beside it.
    cold=(); [ "$profile" = cpu ] && cold=(--cold)
    "$BIN/actor" bench --config "configs/$profile.toml" --steps "$STEPS" --actor-steps "$ACTOR_STEPS" "${cold[@]}" \
      --json "$OUT/raw/actor_$profile.json" | tee "$OUT/raw/actor_$profile.txt"
    stamp "actor_$profile"
  done
fi

if want transport; then
  echo "==> transport: iceoryx2 vs Unix socket + bincode vs memcpy"
  "$BIN/examples/bench_transport" --messages "$MESSAGES" --json "$OUT/raw/transport.json" | tee "$OUT/raw/transport.txt"
fi

if want bridge; then
  echo "==> bridge: remote (zenoh over loopback TCP) vs local iceoryx2 slice delivery"
  "$BIN/examples/bench_bridge" --messages "$((MESSAGES / 2))" --json "$OUT/raw/bridge.json" | tee "$OUT/raw/bridge.txt"
fi

if want models; then
  echo "==> learner update vs PyTorch (and policy decisions), one thread"
  "$BIN/examples/bench_models" --updates "$UPDATES" --json "$OUT/raw/models.json" | tee "$OUT/raw/models.txt"
  stamp models
fi

# RSS and private (Pss-based) memory of every process of one role, in MB, as JSON numbers.
memory_of() {
  local pattern="$1" rss=0 pss=0 n=0 pid
  for pid in $(pgrep -f "$pattern" || true); do
    [ -r "/proc/$pid/status" ] || continue
    rss=$((rss + $(awk '/^VmRSS:/ {print $2}' "/proc/$pid/status" 2>/dev/null || echo 0)))
    pss=$((pss + $(awk '/^Pss:/ {print $2}' "/proc/$pid/smaps_rollup" 2>/dev/null || echo 0)))
    n=$((n + 1))
  done
  echo "$n $rss $pss"
}

# The parts of pipeline_efficiency_16 (one learner update, one actor step, cpu profile), measured
# just before and just after the 16-actor run: this host's speed drifts by ±20% from one minute to
# the next (notes/performance.md), and the actor and models sections run 10 minutes earlier.
pipeline_parts() {
  "$BIN/actor" bench --config configs/cpu.toml --steps 50 --actor-steps "$ACTOR_STEPS" \
    --json "$OUT/raw/pipeline_actor_$1.json" > /dev/null
  "$BIN/examples/bench_models" --config configs/cpu.toml --no-pytorch --updates "$UPDATES" \
    --json "$OUT/raw/pipeline_models_$1.json" > /dev/null
}

if want scaling; then
  rm -f "$OUT/raw"/pipeline_*.json
  for n in 1 2 4 8 16; do
    dir="$OUT/runs/actors-$n"
    rm -rf "$dir"; mkdir -p "$dir"
    prefix="bench-scale-$n-$$"
    shm_before=$(du -sk /dev/shm | awk '{print $1}')
    if [ "$n" = 16 ]; then echo "==> pipeline parts before the 16-actor run"; pipeline_parts before; fi
    echo "==> scaling: $n actor(s) and the learner for $SCALE_S s"
    timeout -s INT "${SCALE_S}s" "$BIN/learner" launch --config configs/cpu.toml --run-dir "$dir" \
      --set "training.actors=$n" --set "transport.service_prefix=\"$prefix\"" \
      --set training.checkpoint_every=1000000 --set evaluation.validate_every=1000000 \
      > "$dir.log" 2>&1 &
    launcher=$!
    if [ "$n" = 16 ]; then
      sleep $((SCALE_S * 2 / 3))
      read -r na actor_rss actor_pss < <(memory_of "/actor run --config .*actors-16/")
      read -r nl learner_rss learner_pss < <(memory_of "/learner run --config .*actors-16/")
      # iceoryx2 keeps its shared memory as (hash-named) files under /dev/shm: count the growth.
      shm_kb=$(( $(du -sk /dev/shm | awk '{print $1}') - shm_before ))
      cat > "$OUT/raw/memory.json" <<EOF
{"actors_seen": $na, "actor_rss_kb_total": $actor_rss, "actor_pss_kb_total": $actor_pss,
 "learners_seen": $nl, "learner_rss_kb": $learner_rss, "learner_pss_kb": $learner_pss, "dev_shm_kb": $shm_kb}
EOF
    fi
    wait "$launcher" || true
    if [ "$n" = 16 ]; then echo "==> pipeline parts after the 16-actor run"; pipeline_parts after; fi
  done
  stamp scaling
fi

if want pipeline; then
  echo "==> pipeline: 16 actors, the parts timed inside the run between its windows"
  PIPELINE_ARGS=(--cycles 5)
  if [ "$QUICK" = 1 ]; then PIPELINE_ARGS=(--cycles 2 --window 8 --warm-up 10); fi
  python3 scripts/bench_pipeline.py --bin "$BIN" --config configs/cpu.toml --actor-steps "$ACTOR_STEPS" \
    --updates "$UPDATES" "${PIPELINE_ARGS[@]}" --out "$OUT/raw/pipeline_interleaved.json"
  stamp pipeline
fi

# lavapipe draws every frame on its queue's submit thread (Mesa starts one for every queue), so
# each env step hands the core to another thread; GL draws the same bytes on the calling thread
# (notes/performance.md, "The renderer"). The cpu profile uses GL; this is the figure behind that
# choice, two cycles per run, in an order that cancels a steady drift.
if want renderer; then
  RENDERER_ARGS=(--cycles 2)
  if [ "$QUICK" = 1 ]; then RENDERER_ARGS=(--cycles 1 --window 8 --warm-up 10); fi
  rm -f "$OUT/raw"/renderer_*.json
  i=0
  for backend in vulkan gl gl vulkan; do
    i=$((i + 1))
    echo "==> renderer: 16 actors drawing with $backend ($i of 4)"
    python3 scripts/bench_pipeline.py --bin "$BIN" --config configs/cpu.toml --actor-steps "$ACTOR_STEPS" \
      --updates "$UPDATES" "${RENDERER_ARGS[@]}" --set "playroom.render_backend=\"$backend\"" \
      --out "$OUT/raw/renderer_${i}_${backend}.json"
  done
  stamp renderer
fi

# The Python environments (shared/gym) against the playroom alone, stepped from the same process.
if want gym; then
  echo "==> gym: PlayroomEnv and PlayroomVectorEnv against the playroom alone"
  scripts/setup.sh --quiet
  GYM_ROUNDS=9; [ "$QUICK" = 1 ] && GYM_ROUNDS=1
  # The Rust playroom's own rate (physics + render + readback), measured in the same section.
  "$BIN/actor" bench --config configs/cpu.toml --steps "$STEPS" --actor-steps 0 --json "$OUT/raw/gym_rust.json" >/dev/null
  .venv/bin/python scripts/bench_gym.py --rounds "$GYM_ROUNDS" --json "$OUT/raw/gym.json" --rust-json "$OUT/raw/gym_rust.json" \
    | tee "$OUT/raw/gym.txt"
  stamp gym
fi

echo "==> report"
python3 scripts/bench_report.py --dir "$OUT" --warm-up 25
echo "==> wrote $OUT/report.md and $OUT/report.json"
