#!/usr/bin/env bash
# Reproduce the paper's Table 1 and figures for one profile:
#   1. generate the validation and transfer datasets (once per profile and seed);
#   2. train each variant for M minutes with 16 actors (`learner launch`), keeping every checkpoint;
#   3. evaluate every checkpoint on the ID validation sets, probe the final encoders on the transfer
#      sets, draw the figures and the self-prediction maps of a rollout of each trained agent, and
#      record a video of each (replay.gif) with its Figure 5 view (selfpred/figure5.png);
#   4. write results/<profile>/report.md and report.json.
# Runs resume from their checkpoints when rerun, so an interrupted reproduction can carry on.
#
# Usage: scripts/reproduce.sh [--profile cpu] [--minutes M] [--variants "ID-SP ID-RP ..."]
#                             [--parallel N] [--actors N] [--skip-train] [--skip-eval] [--bin DIR]
#                             [--set SECTION.KEY=VALUE]...
# --bin DIR runs binaries copied elsewhere (so rebuilding the tree cannot touch a running reproduction).
# --set overrides the profile for every training run (repeatable), e.g. evaluation.record_losses=true.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
INVOCATION="scripts/reproduce.sh $*"

PROFILE=cpu
MINUTES=60
VARIANTS="ID-SP ID-RP LF-SP IDRW-SP IDRW-RP"
PARALLEL=2
ACTORS=16
TRAIN=1
EVAL=1
BIN=""
SETS=()
while [ $# -gt 0 ]; do
  case "$1" in
    --profile) PROFILE="$2"; shift 2 ;;
    --minutes) MINUTES="$2"; shift 2 ;;
    --variants) VARIANTS="$2"; shift 2 ;;
    --parallel) PARALLEL="$2"; shift 2 ;;
    --actors) ACTORS="$2"; shift 2 ;;
    --skip-train) TRAIN=0; shift ;;
    --skip-eval) EVAL=0; shift ;;
    --bin) BIN="$2"; shift 2 ;;
    --set) SETS+=(--set "$2"); shift 2 ;;
    -h|--help) sed -n '2,14p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "reproduce.sh: unknown option '$1' (try --help)" >&2; exit 2 ;;
  esac
done
CONFIG="configs/$PROFILE.toml"
[ -f "$CONFIG" ] || { echo "reproduce.sh: --profile: no $CONFIG" >&2; exit 2; }
[[ "$MINUTES" =~ ^[0-9]+$ ]] || { echo "reproduce.sh: --minutes must be a whole number" >&2; exit 2; }

if [ -z "$BIN" ]; then scripts/setup.sh --quiet --no-python; BIN=target/release; fi
source scripts/env.sh
OUT="results/$PROFILE"
RUNS="$OUT/runs"
mkdir -p "$RUNS"
START=$(date +%s)
echo "$INVOCATION" >> "$OUT/command.txt"

train() {
  local v="$1" dir="$RUNS/$1" resume=()
  # A run directory with rows or checkpoints is only continued (learner launch refuses otherwise).
  { [ -s "$dir/metrics.csv" ] || [ -n "$(ls -A "$dir/checkpoints" 2>/dev/null)" ]; } && resume=(--resume)
  echo "==> training $v for $MINUTES minutes ($ACTORS actors) in $dir"
  # SIGINT after M minutes: the launcher stops every process cleanly and the learner checkpoints.
  timeout -s INT "${MINUTES}m" "$BIN/learner" launch --config "$CONFIG" --run-dir "$dir" "${resume[@]}" \
    --set "model.variant=$v" --set "training.actors=$ACTORS" --set "training.keep_checkpoints=0" \
    --set "transport.service_prefix=\"playroom-repro-$v\"" "${SETS[@]}" > "$dir.launch.log" 2>&1 || true
}

if [ "$TRAIN" = 1 ]; then
  running=0
  for v in $VARIANTS; do
    mkdir -p "$RUNS/$v"
    train "$v" &
    running=$((running + 1))
    if [ "$running" -ge "$PARALLEL" ]; then wait -n; running=$((running - 1)); fi
  done
  wait
fi

[ "$EVAL" = 1 ] || exit 0
DATA="$(sed -n 's/^dataset_dir = "\(.*\)"/\1/p' "$CONFIG")"
if [ -f "$DATA/id_easy/manifest.json" ] && [ -f "$DATA/recognition/manifest.json" ]; then
  echo "==> datasets present in $DATA (delete it to regenerate)"
else
  echo "==> datasets ($CONFIG)"
  "$BIN/actor" dataset --config "$CONFIG"
fi

for v in $VARIANTS; do
  dir="$RUNS/$v"
  [ -d "$dir/checkpoints" ] || { echo "reproduce.sh: $v has no checkpoints; skipping its evaluation" >&2; continue; }
  echo "==> validating the checkpoints of $v"
  "$BIN/learner" validate --run-dir "$dir"
  echo "==> probing the encoders of $v"
  "$BIN/learner" probe --run-dir "$dir"
  echo "==> self-prediction maps of $v (a 32-step rollout of the trained agent)"
  "$BIN/learner" export --run-dir "$dir"
  rm -rf "$OUT/figures/selfpred-$v"
  "$BIN/actor" selfpred --config "$dir/config.toml" --weights "$dir/weights.safetensors" --steps 33 \
    --out "$OUT/figures/selfpred-$v"
  echo "==> a video of $v and its Figure 5 view (the report links them)"
  "$BIN/actor" replay --config "$dir/config.toml" --weights "$dir/weights.safetensors" --out "$dir/replay.gif" --label "$v"
  "$BIN/actor" selfpred --config "$dir/config.toml" --weights "$dir/weights.safetensors" --steps 200 \
    --figure5-only --out "$dir/selfpred"
done

echo "==> figures"
plot_args=()
for v in $VARIANTS; do [ -f "$RUNS/$v/metrics.csv" ] && plot_args+=(--run-dir "$RUNS/$v"); done
"$BIN/learner" plot "${plot_args[@]}" --out "$OUT/figures"

echo "==> report"
"$BIN/learner" report "${plot_args[@]}" --out "$OUT" \
  --wall-s $(( $(date +%s) - START )) --command "$(cat "$OUT/command.txt")" --minutes "$MINUTES"
echo "==> wrote $OUT/report.md and $OUT/report.json"
