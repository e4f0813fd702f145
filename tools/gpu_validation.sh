#!/usr/bin/env bash
# The GPU figures of docs/performance.md and docs/validation/, in one go, on a machine with warp importable
# (e.g. PYTHONPATH set to an unpacked Warp wheel). Writes JSON/text into $1.
#   tools/gpu_validation.sh OUTDIR [DEVICE]
set -uo pipefail
out=${1:?output folder}; dev=${2:-cuda:0}; root=$(cd "$(dirname "$0")/.." && pwd)
mkdir -p "$out"; cd /tmp || exit 1
export PYTHONUNBUFFERED=1 WARP_IMPACT_TEST_DEVICES=$dev
python3 -m pytest "$root/tests" -q -p no:cacheprovider 2>&1 | tail -3 > "$out/pytest.txt"
python3 "$root/tools/bench_sph.py" --device "$dev" --out "$out/bench_sph.json" > /dev/null 2> "$out/bench_sph.log"
python3 "$root/tools/bench_neighbors.py" --device "$dev" --out "$out/bench_neighbors.json" > /dev/null 2> "$out/bench_neighbors.log"
for p in float64 float32; do
  python3 "$root/tools/taylor_ladder.py" --device "$dev" --across 12,24,48 --speeds 252,402 --precision $p \
    --markdown > "$out/taylor_$p.txt" 2> "$out/taylor_$p.log"
done
python3 "$root/tools/bench_wilkins.py" --device "$dev" --out "$out/bench_wilkins.json" > /dev/null 2> "$out/bench_wilkins.log"
for p in float32 float64; do  # docs/performance.md: batched sweeps (20000 particles a case, 16 cases, batches of 8)
  python3 "$root/tools/bench_batched.py" --device "$dev" --precision $p --out "$out/bench_batched_$p.json" \
    > /dev/null 2> "$out/bench_batched_$p.log"
done
python3 "$root/tools/taylor_ladder.py" --device "$dev" --across 12,24 --speeds 252,402 --method wilkins --mesh quad \
  --markdown > "$out/taylor_wilkins_quad.txt" 2> "$out/taylor_wilkins_quad.log"
cat "$out/pytest.txt"; tail -8 "$out/taylor_float64.txt"; tail -8 "$out/taylor_float32.txt"; tail -6 "$out/taylor_wilkins_quad.txt"
