#!/usr/bin/env bash
# One prepared device check: everything pvr-gym can only learn on a GPU machine, in <= 8 minutes on
# one H100-class GPU with 16 CPU cores, written to one folder.
#
#   bash scripts/device-check.sh [--out DIR] [--dry-run]
#
# Steps (each under its own time limit; a step that fails or times out is recorded and the rest run):
#   0. the lock this venv was installed from (requirements/gpu.lock: PVR_GYM_LOCK=gpu bash scripts/setup.sh
#      over the machine's own CUDA torch; or cpu.lock, whose PyPI torch is a CUDA 13 build)
#   1. pvr-gym doctor (GL vendor/renderer, ms per render, torch/CUDA, GPU memory, bf16, weights)
#   2. the GPU tests (pytest -m gpu: CUDA features vs CPU features, vector env on CUDA, overlap on CUDA)
#   3. pvr-gym throughput --device cuda for EfficientNet-Lite2, random-weight ViT-B/16 and ResNet-50:
#      render workers (R), encoder (E), naive, batched (render, then encode) and overlapped pipelines
#   4. a slice of the paper suite: BinPicking, global+te and afa+te, seed 0, on cuda in bf16
#      (resumable: rerunning the script continues it)
# --dry-run runs on a CPU-only machine: the GPU tests skip (recorded as skipped, with the reason), the throughput uses a simulated encoder
# (no CPU, like an accelerator) at a small size, and the paper slice is skipped. The tests run it.
set -uo pipefail
cd "$(dirname "$0")/.."

OUT=device-check
DRY=0
while [ $# -gt 0 ]; do
  case "$1" in
    --out) OUT=$2; shift 2 ;;
    --dry-run) DRY=1; shift ;;
    -h|--help) sed -n '2,17p' "$0"; exit 0 ;;
    *) echo "device-check: unknown argument '$1' (valid: --out DIR, --dry-run)" >&2; exit 2 ;;
  esac
done
BIN=${PVR_GYM_VENV:-.venv}/bin
if [ ! -x "$BIN/pvr-gym" ]; then
  echo "device-check: $BIN/pvr-gym not found; run bash scripts/setup.sh first" >&2
  exit 2
fi
mkdir -p "$OUT"
: > "$OUT/steps.tsv"
FAILED=0

step() {  # step NAME SECONDS COMMAND... : output to $OUT/NAME.txt, one line in steps.tsv
  local name=$1 limit=$2; shift 2
  local start rc
  start=$(date +%s)
  echo "[device-check] $name (limit ${limit}s): $*"
  timeout "$limit" "$@" > "$OUT/$name.txt" 2>&1
  rc=$?
  printf '%s\t%s\t%s\n' "$name" "$rc" "$(( $(date +%s) - start ))" >> "$OUT/steps.tsv"
  if [ "$rc" != 0 ]; then
    FAILED=1
    echo "[device-check] $name: exit $rc (see $OUT/$name.txt)"
  fi
}

if [ "$DRY" = 1 ]; then
  DEVICE=cpu; DTYPE=fp32; ENVS=2; SECONDS_PER_ROW=1; PVRS=(efficientnet-lite2)
  SIM=(--simulate-encoder-ms 20)
else
  DEVICE=cuda; DTYPE=bf16; ENVS=8; SECONDS_PER_ROW=3; PVRS=(efficientnet-lite2 random-vitb16 random-rn50)
  SIM=()
fi

# Which lock this venv matches: informative (a GPU image's own torch and packages are outside both).
if "$BIN/python" pvr_gym/lockfile.py matches gpu > "$OUT/lock.txt" 2>&1; then LOCKED=gpu.lock
elif "$BIN/python" pvr_gym/lockfile.py matches cpu > "$OUT/lock.txt" 2>&1; then LOCKED=cpu.lock
else LOCKED="none, outside the locks: see lock.txt"; fi
printf 'lock\t0 (%s)\t0\n' "$LOCKED" >> "$OUT/steps.tsv"
step doctor 90 "$BIN/pvr-gym" doctor --no-verify --json "$OUT/doctor.json"
step gpu-tests 150 "$BIN/python" -m pytest -q -rs -m gpu tests/test_gpu.py -p no:cacheprovider
# pytest exits 0 when every GPU test skips: that is no check. Say why no GPU test ran (a CPU-only torch
# build, or a CUDA build that sees no GPU: driver too old or absent) and count it as a failure on a real run.
GPU_PASSED=$(grep -Eo '[0-9]+ passed' "$OUT/gpu-tests.txt" | tail -n 1 | cut -d' ' -f1)
if [ "${GPU_PASSED:-0}" = 0 ] && [ "$(tail -n 1 "$OUT/steps.tsv" | cut -f2)" = 0 ]; then
  WHY=$("$BIN/python" - <<'PY' 2>&1 | tail -n 1
import torch
if torch.version.cuda is None:
    print(f"torch {torch.__version__} is a CPU-only build (install a CUDA build of torch)")
elif not torch.cuda.is_available():
    try:
        torch.cuda.init()
        detail = ""
    except Exception as e:  # the driver's own words, e.g. "found no NVIDIA driver" or "driver too old"
        detail = ": " + str(e).splitlines()[0][:200]
    print(f"torch {torch.__version__} is built for CUDA {torch.version.cuda} but sees no usable GPU (driver missing or too old?){detail}")
else:
    print("CUDA is available, yet every GPU test skipped (see gpu-tests.txt)")
PY
)
  WHY=${WHY//$'\t'/ }
  SECS=$(tail -n 1 "$OUT/steps.tsv" | cut -f3)
  sed -i '$d' "$OUT/steps.tsv"
  if [ "$DRY" = 1 ]; then
    printf 'gpu-tests\tskipped (dry run, no GPU test ran: %s)\t%s\n' "$WHY" "$SECS" >> "$OUT/steps.tsv"
  else
    printf 'gpu-tests\t3 (no GPU test ran: %s)\t%s\n' "$WHY" "$SECS" >> "$OUT/steps.tsv"
    FAILED=1
    echo "[device-check] gpu-tests: FAILED, no GPU test ran: $WHY" >&2
  fi
fi
for pvr in "${PVRS[@]}"; do
  step "throughput-$pvr" 100 "$BIN/pvr-gym" throughput --pvr "$pvr" --device "$DEVICE" --dtype "$DTYPE" \
    --num-envs "$ENVS" --render-profile fast --seconds "$SECONDS_PER_ROW" \
    --rows render,encoder,naive,batched,overlapped "${SIM[@]}"
done
if [ "$DRY" = 1 ]; then
  printf 'paper-slice\tskipped (dry run: needs a GPU)\t0\n' >> "$OUT/steps.tsv"
else
  step paper-slice 210 "$BIN/pvr-gym" bench --suite paper --tasks BinPicking --methods global+te,afa+te \
    --seeds 0 --device cuda --dtype bf16 --out "$OUT/paper-slice"
fi

{
  echo "# pvr-gym device check ($(date -u +%Y-%m-%dT%H:%M:%SZ)$( [ "$DRY" = 1 ] && echo ', dry run'))"
  echo
  echo "| step | exit | seconds |"
  echo "|---|---|---:|"
  while IFS=$'\t' read -r name rc secs; do echo "| $name | $rc | $secs |"; done < "$OUT/steps.tsv"
  for f in "$OUT"/lock.txt "$OUT"/doctor.txt "$OUT"/throughput-*.txt; do
    [ -f "$f" ] || continue
    echo
    echo "## $(basename "$f" .txt)"
    echo
    grep -E '^\||^all needed|^FAILED|^throughput:|^installed from|^outside the lock|^no lock' "$f"
  done
  if [ -f "$OUT/paper-slice.txt" ]; then
    echo
    echo "## paper-slice"
    echo
    grep -E '^\||wall time|^\[' "$OUT/paper-slice.txt" | tail -n 40
  fi
} > "$OUT/summary.md"
echo "[device-check] wrote $OUT/summary.md"
exit $FAILED
