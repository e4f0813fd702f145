# One call's worth of GPU work, by stage, on the lent machine (after tools/device/setup.sh, from the repo root):
#   source tools/device/setup.sh; bash tools/device/round.sh STAGE [SECONDS]
# Writes text/JSON into $OUT (the device tool brings it back). Stages, each under ~9 minutes on an H100/H200:
#   suite    batched_diag.py, the default test suite on cuda:0, determinism.py
#   quick    batched_diag.py and the restart / batched / checkpoint tests
#   hard     tests/hard at the large sizes, slow ones included (HARD_K: a -k expression)
#   ladder   the Wilkins Taylor ladders (quad / triangle / polygon, 12-24-48 across, 252 and 402 m/s)
#   bench    bench_sph, bench_wilkins, bench_batched (float32, float64)
#   local    local_steps.py at 48 across (80 us) and 400 across (1e6 cells, 0.5 us)
#   cost     accuracy_cost.py on cuda:0
#   sweep    bench_sweep.py: scenarios/bench_coating.toml, 8 cases one by one, 256 streamed through --batch auto
#   window   the window of copper on copper by every criterion at 32 across R (scenarios/window_cu_resolution.toml,
#            docs/window.md: resolution dependence; RES to change the rung, e.g. RES=32,64)
#   verlet   tests/test_verlet.py and test_stages.py on cuda:0, bench_sph.py --skin 0,0.2 (Verlet lists on CUDA)
#   lip      the coating scenes at 32 across (the crater lip, docs/notes/2026-12-18-crater-lip.md): the study's
#            rows through tools/study_table.py on cuda:0 (LIP_ROWS to choose: hot_nanoparticle_300,... two_particles)
#   sphere3d tools/sphere_wall_3d.py: the 3D quarter sphere on a wall against axisymmetry above the CPU's rungs
#            (ACROSS, default 24,48 across R; docs/validation/sphere_wall_3d.md; GPU, not run yet)
#   contact3d  tests/test_contact3d.py on cuda:0 (slow included: the oblique half model against the full one),
#            then scenarios/oblique_cu.toml (40 across, 40 ns, half model) timed at each of ANGLES (degrees from
#            the normal, default "30 45"; issue 19: under 10 minutes each on one H100; frames off)
#   coating3d  scenarios/coating_buildup_3d.toml (50 copper particles in 3D, 3.6e5 SPH particles; COUNT: fewer, the
#            end time 40 ns after the last arrival) on cuda:0, frames off: the deposit numbers (JSON), summary.json,
#            history.csv and the figures deposit.png / energy.png (docs/coating.md: 3D; GPU, not run yet)
#   art3d    tests/test_art_shift_3d.py and test_artificial_stress.py on cuda:0, then tools/sphere_wall_3d.py with
#            numerics.artificial_stress at EPS (default "0.2 0.3") at ACROSS (default 24) across R (GPU, not run yet)
#   bench3d  bench_sph.py --geometry 3d: the 3D corrected elastic-plastic step at 1e6, 8e6, 1e7 particles in float32
#            and 1e6 in float64 (issue 19: >= 5e8 particle-steps/s at 8e6 float32 on one H100; 1e7 fits)
#   three_d  tests/test_sph3d.py, test_conduction3d.py, test_stages.py on cuda:0 (3D: one SPH factory, conduction)
#   bytes    bench_sph.py --ncu (1e6 particles, float32 and float64): the computed bytes model beside the DRAM
#            bytes Nsight Compute measures ("not available" without ncu; BYTES_SIZES: other sizes)
set -u
stage=${1:?stage}; budget=${2:-540}; dev=cuda:0
out=${OUT:-/tmp/out}; mkdir -p "$out"; cd /tmp || exit 1
T() { timeout "$1" "${@:2}"; }  # each part under its own limit so that the call returns what it has
case $stage in
  suite)  # the batch diagnosis first: it is the open question (docs/robustness.md: on CUDA)
    T 120 python3 "$REPO/tools/device/batched_diag.py" "$REPO" $dev 150 2>&1 | grep -v "^Module" | tee "$out/batched_diag.txt"
    T 300 python3 -m pytest "$REPO/tests" -q -p no:cacheprovider -rfE --junitxml="$out/suite.xml" > "$out/suite.txt" 2>&1
    tail -5 "$out/suite.txt"; grep -E "^(FAILED|ERROR)" "$out/suite.txt" | head -40
    T 90 python3 "$REPO/tools/device/determinism.py" "$REPO" $dev 2>&1 | tee "$out/determinism.txt"
    ;;
  quick)  # the batch diagnosis, then only the tests changed since the last GPU run (restart, batched, hard)
    T 120 python3 "$REPO/tools/device/batched_diag.py" "$REPO" $dev 150 2>&1 | grep -v "^Module" | tee "$out/batched_diag.txt"
    T 240 python3 -m pytest "$REPO/tests" -q -p no:cacheprovider -rfExX -k "restart or batched or checkpoint" \
      > "$out/quick.txt" 2>&1
    tail -5 "$out/quick.txt"; grep -E "^(FAILED|ERROR|XPASS)" "$out/quick.txt" | head -40
    ;;
  hard)  # the hard cases at their large sizes (tests/hard/conftest.py), slow ones included, one line per test
    WARP_IMPACT_HARD_LARGE=1 T "$budget" python3 -m pytest "$REPO/tests/hard" -v -p no:cacheprovider -rfExX \
      -m "slow or not slow" ${HARD_K:+-k "$HARD_K"} --durations=0 2>&1 | tee "$out/hard_large.txt" | grep -E "PASS|FAIL|ERROR|XPASS|xfail|XFAIL|SKIP"
    tail -3 "$out/hard_large.txt"
    ;;
  ladder)
    for m in polygon:280 quad:120 triangle:120; do
      t=${m#*:}; m=${m%:*}
      T $t python3 "$REPO/tools/taylor_ladder.py" --device $dev --method wilkins --mesh $m \
        --across 12,24,48 --speeds 402,252 --markdown > "$out/ladder_$m.txt" 2> "$out/ladder_$m.log"
      cat "$out/ladder_$m.log" | grep "^{" | cut -c1-400
    done
    ;;
  bench)
    T 150 python3 "$REPO/tools/bench_sph.py" --device $dev --out "$out/bench_sph.json" > /dev/null 2> "$out/bench_sph.log"
    T 100 python3 "$REPO/tools/bench_wilkins.py" --device $dev --out "$out/bench_wilkins.json" > /dev/null 2> "$out/bench_wilkins.log"
    for p in float32 float64; do
      T 90 python3 "$REPO/tools/bench_batched.py" --device $dev --precision $p --out "$out/bench_batched_$p.json" \
        > /dev/null 2> "$out/bench_batched_$p.log"
    done
    for f in "$out"/*.json; do echo "== $f"; head -c 3000 "$f"; echo; done
    ;;
  local)
    for a in 48:80e-6 400:0.5e-6; do  # a launch-bound mesh (15k cells) and a large one (1e6 cells, short run)
      e=${a#*:}; a=${a%:*}
      T $((budget / 2)) python3 "$REPO/tools/local_steps.py" --device $dev --across $a --end $e > "$out/local_steps_$a.json" \
        2> "$out/local_steps_$a.log"
      cat "$out/local_steps_$a.json"
    done
    ;;
  sweep)
    T 520 python3 "$REPO/tools/bench_sweep.py" --device $dev --cases ${CASES:-256} --batch ${BATCH:-auto} \
      --one-by-one ${ONE:-8} --out "$out/bench_sweep.json" > "$out/bench_sweep.txt" 2> "$out/bench_sweep.log"
    cat "$out/bench_sweep.json"; tail -5 "$out/bench_sweep.log"
    ;;
  cost)
    T "$budget" python3 "$REPO/tools/accuracy_cost.py" --device $dev --out "$out/accuracy_cost_cuda.json" \
      --png "$out/accuracy_cost_cuda.png" --markdown > "$out/accuracy_cost.md" 2> "$out/accuracy_cost.log"
    cat "$out/accuracy_cost.md" | head -80
    ;;
  window)  # GPU, not run yet: the rungs above the CPU's 8 and 16 across R (one by one on CUDA while batches are refused)
    T "$budget" python3 -m warp_impact window "$REPO/scenarios/window_cu_resolution.toml" --device $dev \
      --resolution ${RES:-32} --out "$out/window_cu_res${RES:-32}" --force > "$out/window.txt" 2>&1
    tail -5 "$out/window.txt"; python3 "$REPO/tools/window_table.py" "$out/window_cu_res${RES:-32}/window.json"
    rm -rf "$out/window_cu_res${RES:-32}/runs"  # the per-run files: too many to bring back
    ;;
  bytes)  # fails soft: without ncu (or its counters) the JSON says why, the model figures still come back
    T "$budget" python3 "$REPO/tools/bench_sph.py" --device $dev --sizes ${BYTES_SIZES:-1e6} --min-time 0.5 --ncu \
      --out "$out/bench_bytes.json" > /dev/null 2> "$out/bench_bytes.log"
    tail -5 "$out/bench_bytes.log"
    python3 - "$out/bench_bytes.json" <<'PY' 2>&1 | tee "$out/bench_bytes.txt"
import json, sys
for r in json.load(open(sys.argv[1]))["results"]:
    m = r.get("dram_measured", {})
    print(r["particles"], r["precision"], "model %.0f B (hand %.0f), fraction %s" % (r["bytes_per_particle_step"],
          r["bytes_per_particle_step_hand"], r["bandwidth_fraction"]), "| ncu:", m.get("status"),
          "%.0f B, measured/model %.3f" % (m["bytes_per_particle_step"], m["measured_over_model"]) if m.get("status") == "ok" else "")
    for k, v in sorted(m.get("by_kernel", {}).items(), key=lambda kv: -kv[1])[:12]:
        print("   %-60s %8.1f B" % (k[:60], v))
PY
    ;;
  verlet)  # [numerics] neighbour_skin on CUDA: the conditional build in the captured graph (wp.capture_if), then
    # the CUDA step cost with skin 0 and 0.2 side by side (GPU figures: label them so)
    T 240 python3 -m pytest "$REPO/tests/test_verlet.py" "$REPO/tests/test_stages.py" -q -p no:cacheprovider -rfE \
      > "$out/verlet_tests.txt" 2>&1
    tail -5 "$out/verlet_tests.txt"; grep -E "^(FAILED|ERROR)" "$out/verlet_tests.txt" | head -20
    T 200 python3 "$REPO/tools/bench_sph.py" --device $dev --sizes 1e4,1e6 --skin 0,0.2,0,0.2 \
      --out "$out/bench_verlet.json" > /dev/null 2> "$out/bench_verlet.log"
    grep "N=" "$out/bench_verlet.log"
    ;;
  lip)  # the 32-across coating rows that take 30-100 min each on the 2-core CPU (one JSON line per row; GPU
    # figures: label them so in docs/validation/study.md)
    for row in $(echo "${LIP_ROWS:-hot_nanoparticle_400,hot_nanoparticle_500,hot_nanoparticle_300,two_particles}" | tr , ' '); do
      T $((budget / 4)) python3 "$REPO/tools/study_table.py" --run "$row" --across 32 --device $dev \
        --record "$out/study32_cuda.json" 2> "$out/lip_$row.log" | cut -c1-600
    done
    ;;
  sphere3d)  # GPU, not run yet: the rungs above the CPU's 6-24 across R (3D quarter model and its axisymmetric twin)
    T "$budget" python3 "$REPO/tools/sphere_wall_3d.py" --device $dev --across ${ACROSS:-24,48} \
      --json "$out/sphere_wall_3d.json" --markdown > "$out/sphere_wall_3d.md" 2> "$out/sphere_wall_3d.log"
    cat "$out/sphere_wall_3d.md"; grep -v "^Module" "$out/sphere_wall_3d.log" | tail -3 | cut -c1-400
    ;;
  contact3d)  # 3D penalty contact on CUDA (the neighbour grid shared in the captured step), then the oblique impact
    WARP_IMPACT_TEST_DEVICES=$dev T 240 python3 -m pytest "$REPO/tests/test_contact3d.py" -q -p no:cacheprovider \
      -rfExX -m "slow or not slow" --durations=0 > "$out/contact3d_tests.txt" 2>&1
    tail -12 "$out/contact3d_tests.txt"
    for a in ${ANGLES:-30 45}; do
      v=$(python3 -c "import math; t = math.radians($a); print(f'[{500 * math.sin(t)!r}, {-500 * math.cos(t)!r}, 0.0]')")
      T $(( (budget - 240) / 2 )) python3 -m warp_impact run "$REPO/scenarios/oblique_cu.toml" --device $dev \
        --set "body.p.velocity=$v" --set output.every=0 --out "$out/oblique_$a" --force --quiet > "$out/oblique_$a.txt" 2>&1
      python3 - "$out/oblique_$a/summary.json" "$a" <<'PY' 2>&1 | tee -a "$out/oblique.txt"
import json, sys
d = json.load(open(sys.argv[1]))
p = d["bodies"]["p"]
print(f"angle {sys.argv[2]}: counts {d.get('counts')} steps {d.get('steps')} wall {d.get('wall_time_s')} s "
      f"energy_error {d.get('energy_error')} p extents x {p.get('x_min')}..{p.get('x_max')} "
      f"y {p.get('y_min')}..{p.get('y_max')} z ..{p.get('z_max')} momentum {p.get('momentum')} mass {p.get('mass')}")
PY
    done
    ;;
  bench3d)  # the 3D step's throughput (bench_sph.py --geometry 3d); the JSON's headline numbers printed
    T 360 python3 "$REPO/tools/bench_sph.py" --device $dev --geometry 3d --sizes ${SIZES3D:-1e6,8e6,1e7} \
      --precision float32 --out "$out/bench_sph_3d_f32.json" > /dev/null 2> "$out/bench_sph_3d_f32.log"
    T 120 python3 "$REPO/tools/bench_sph.py" --device $dev --geometry 3d --sizes 1e6 --precision float64 \
      --out "$out/bench_sph_3d_f64.json" > /dev/null 2> "$out/bench_sph_3d_f64.log"
    grep -h "N=" "$out"/bench_sph_3d_*.log
    ;;
  three_d)  # geometry = "3d" on CUDA: the one SPH factory (build_sph(dim=3)), 3D conduction, initial and fixed regions
    T "$budget" python3 -m pytest "$REPO/tests/test_sph3d.py" "$REPO/tests/test_conduction3d.py" \
      "$REPO/tests/test_stages.py" -q -p no:cacheprovider -rfE > "$out/three_d.txt" 2>&1
    tail -5 "$out/three_d.txt"; grep -E "^(FAILED|ERROR)" "$out/three_d.txt" | head -20
    ;;
  art3d)  # GPU, not run yet: the 3D artificial stress and particle shift on CUDA (tests), then the sphere on the wall
    # with the artificial stress at EPS (default "0.2 0.3") at ACROSS (default 24) across R
    WARP_IMPACT_TEST_DEVICES=$dev T 120 python3 -m pytest "$REPO/tests/test_art_shift_3d.py" \
      "$REPO/tests/test_artificial_stress.py" -q -p no:cacheprovider -rfE > "$out/art3d_tests.txt" 2>&1
    tail -5 "$out/art3d_tests.txt"; grep -E "^(FAILED|ERROR)" "$out/art3d_tests.txt" | head -20
    for e in ${EPS:-0.2 0.3}; do
      T $(( (budget - 120) / 2 )) python3 "$REPO/tools/sphere_wall_3d.py" --device $dev --across ${ACROSS:-24} \
        --set numerics.artificial_stress=$e --json "$out/sphere_wall_3d_as$e.json" --markdown \
        > "$out/sphere_wall_3d_as$e.md" 2> "$out/sphere_wall_3d_as$e.log"
      cat "$out/sphere_wall_3d_as$e.md"; grep -v "^Module" "$out/sphere_wall_3d_as$e.log" | tail -3 | cut -c1-400
    done
    ;;
  coating3d)  # GPU, not run yet: the 3D coating; history.csv is written as it goes (what a cut-off run reached)
    n=${COUNT:-50}; end=$(python3 -c "print(repr(($n - 1) * 10e-9 + 40e-9))")
    T "$budget" python3 "$REPO/scenarios/coating_buildup.py" --scene "$REPO/scenarios/coating_buildup_3d.toml" \
      --device $dev --out "$out/coating3d" --set output.every=0 --set stream.0.count=$n --set scene.end_time=$end \
      > "$out/coating3d.txt" 2> "$out/coating3d.log"
    cat "$out/coating3d.txt"; grep -v "^Module" "$out/coating3d.log" | tail -3 | cut -c1-400
    tail -1 "$out/coating3d/history.csv" | cut -c1-200
    ;;
  *) echo "unknown stage $stage"; exit 2 ;;
esac
