#!/bin/bash
# The population trainer's CUDA checks and throughput figures, as one script for a GPU machine.
#
#   bash scripts/device_population.sh [OUT]      (OUT: where results go; default ./device-results)
#
# DEVICE=cpu BENCH_ARGS="--members 1,2 --grid-methods gsd --concurrent 1 --iterations 2" runs the same
# steps on CPU (how the script itself is tested without a GPU).
#
# On a machine where the project is installed with a CUDA build of torch it runs as is. On a bare
# GPU image that has torch, numpy, scipy, matplotlib, rich and safetensors but not gymnasium, put
# its wheels in .whl/ first; they and the project are then installed under /tmp/site, offline:
#   pip download --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
#       --platform manylinux2014_x86_64 -d .whl gymnasium==1.4.0 farama-notifications==0.0.6
#
# 1. Correctness on CUDA: a smoke-tier sweep of 3 GSD seeds on PointMaze as one population on the
#    device; every record must say it trained on cuda; the same sweep again must skip (resume); and
#    a rerun into a fresh folder must give the same numbers (same population spec and device); a
#    lone job (--population 1) must train on the device too; and
#    tests/test_population.py's member-independence and kill/resume tests, on the device
#    (GSD_BENCH_TEST_DEVICE).
# 2. Throughput against P, per method, and concurrent populations on DriveLaneshift, with the
#    paper-tier grid's projected wall time: scripts/bench_population_device.py (JSON in OUT).
set -euo pipefail
OUT=${1:-${OUT:-./device-results}}
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1
PY=${PYTHON:-python3}
if ! $PY -c "import gsd_bench" 2>/dev/null; then
    if compgen -G ".whl/*.whl" >/dev/null; then
        $PY -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/site .whl/*.whl
    fi
    $PY -m pip install -q --no-index --no-deps --no-build-isolation --no-compile --target /tmp/site .
    export PYTHONPATH=/tmp/site${PYTHONPATH:+:$PYTHONPATH}
fi
export GSD_BENCH_DEMOS=${GSD_BENCH_DEMOS:-$PWD/demos}
DEVICE=${DEVICE:-cuda}
if [ "$DEVICE" != cpu ]; then
    $PY -c "import torch; assert torch.cuda.is_available(), 'no CUDA device'; print(torch.__version__, torch.cuda.get_device_name(0))"
    nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader || true
fi

echo "== 1. correctness on $DEVICE"
# sweep LOG FOLDER ARGS...: stdout and stderr into LOG (its tail shown if the sweep fails)
sweep() {
    local log=$1 folder=$2; shift 2
    $PY -m gsd_bench.cli sweep --methods gsd --domains pointmaze --splits extrapolation --budget smoke \
        --device "$DEVICE" --workers 1 --no-progress --out "$folder" "$@" > "$log" 2>&1 || { tail -n 40 "$log"; return 1; }
}
sweep "$OUT/sweep_a.log" "$OUT/a" --seeds 0-2 --population 3
sweep "$OUT/sweep_a_again.log" "$OUT/a" --seeds 0-2 --population 3   # all three found done, nothing retrained
sweep "$OUT/sweep_b.log" "$OUT/b" --seeds 0-2 --population 3
sweep "$OUT/sweep_c.log" "$OUT/c" --seeds 0 --population 1           # a lone job trains on the device too
tail -n 2 "$OUT/sweep_a.log" "$OUT/sweep_a_again.log"
# the population fits under torch's deterministic algorithms, warn-only: a kernel without a
# deterministic version on this device names itself here (the rerun check below then tells the cost)
grep -h "deterministic" "$OUT"/sweep_?.log | sort | uniq -c || echo "no kernel warned that it is not deterministic"
$PY - "$OUT" "$DEVICE" <<'EOF'
import json, pathlib, sys
out, device = pathlib.Path(sys.argv[1]), sys.argv[2]
def recs(d):
    return {p.name: json.loads(p.read_text()) for p in sorted((out / d / "pointmaze/extrapolation/gsd").glob("seed?.json"))}
a, b = recs("a"), recs("b")
again = (out / "sweep_a_again.log").read_text()
lone = recs("c")["seed0.json"]
assert lone.get("device", "cpu").startswith(device), f"--population 1 trained on {lone.get('device', 'cpu')!r}"
assert "0 done, 3 skipped" in again, f"the second sweep into the same folder retrained something:\n{again}"
assert len(a) == 3 and a.keys() == b.keys(), (sorted(a), sorted(b))
keys = ("recovery_error", "train_recovery_error", "normalized_return", "extra_metrics", "env_steps")
for name, r in a.items():
    assert r["device"].startswith(device), f"{name}: the record says it trained on {r['device']!r}"
    same = all(r[k] == b[name][k] for k in keys)
    print(f"{name}: device {r['device']}, population {r['population']}; a rerun gives the same numbers: {same}")
    assert same, f"{name}: the same population spec on the same device gave different numbers"
EOF

echo "== 1b. member independence and kill/resume on $DEVICE (the tests that compare populations with populations)"
GSD_BENCH_TEST_DEVICE=$DEVICE $PY -m pytest tests/test_population.py -q -p no:cacheprovider \
    -k "resumes_with_the_same_numbers or leaves_member_1_bit_for_bit" > "$OUT/pytest.log" 2>&1 && tests=ok || tests=FAILED
tail -n 3 "$OUT/pytest.log"; echo "device tests: $tests"   # the throughput runs either way

echo "== 2. throughput"
$PY scripts/bench_population_device.py --device "$DEVICE" ${BENCH_ARGS:-} --json "$OUT/population_device.json"
[ "$tests" = ok ]
