#!/usr/bin/env bash
# The GPU suite: every test_device! test's cuda variant (tests/common/mod.rs), on a GPU machine.
#
#   tests/gpu-suite.sh build DIR   # on the build machine: release test binaries with the cuda
#                                  # feature, and the polyrsa binary, copied into DIR
#   tests/gpu-suite.sh run DIR     # on the GPU machine: run every test binary in DIR
#
# `run` sets POLYRSA_REQUIRE_GPU=1 (a test that finds no usable GPU fails, never skips),
# LD_LIBRARY_PATH=/usr/local/cuda/lib64 (libnvrtc; CUDA_LIB overrides the folder) and POLYRSA_BIN
# (the tests that run the binary: the path cargo compiled into them is the build machine's), and
# runs each binary's `::cuda` tests one at a time (--test-threads=1: one GPU), and every test of
# tests/behaviour.rs with POLYRSA_BEHAVIOUR_BACKEND=cuda (the fixture set: GPU packings equal
# the committed CPU-made files byte for byte; run it from the repository root, where
# tests/fixtures/ is). FILTER (default ::cuda) picks other tests; extra arguments go to every test binary (e.g. --nocapture); each
# binary's output goes to LOGS/NAME.log (default: DIR). BINARIES="engine gpu" runs only those
# test binaries (to split the suite over calls with a time limit).
# It prints one line per binary and a total, and exits 1 if a test failed or none ran.
set -uo pipefail

usage() {
    echo "usage: $0 build DIR | run DIR [TEST-BINARY-ARGUMENTS...]" >&2
    exit 2
}
[ $# -ge 2 ] || usage
mode=$1
dir=$2
shift 2

case "$mode" in
build)
    cd "$(dirname "$0")/.." || exit 2
    mkdir -p "$dir" || exit 2
    # the test binaries cargo builds, named by cargo itself (not guessed from target/deps)
    list=$(mktemp)
    if ! cargo test --release --no-run --message-format=json >"$list"; then
        echo "gpu-suite: cargo test --release --no-run failed" >&2
        exit 1
    fi
    python3 - "$list" "$dir" <<'EOF' || exit 1
import json, os, shutil, subprocess, sys
listing, out = sys.argv[1], sys.argv[2]
copied = []
for line in open(listing):
    try:
        message = json.loads(line)
    except ValueError:
        continue
    if message.get("reason") != "compiler-artifact" or not message.get("executable"):
        continue
    source = message["executable"]
    kind, name = message["target"]["kind"], message["target"]["name"]
    if not message["profile"]["test"]:
        if kind != ["bin"] or name != "polyrsa":
            continue  # the examples: no tests in them
    elif kind != ["test"]:
        name = f"{kind[0]}-{name}"  # the unit tests of src/lib.rs and src/main.rs
    # tests/engine.rs is "engine", the CLI "polyrsa"
    target = os.path.join(out, name)
    shutil.copyfile(source, target)
    os.chmod(target, 0o755)
    # debug information makes them ten times larger; the suite needs none (strip may be missing)
    subprocess.run(["strip", "--strip-debug", target], stderr=subprocess.DEVNULL)
    copied.append(name)
if "polyrsa" not in copied:
    sys.exit("gpu-suite: cargo built no polyrsa binary")
print(f"gpu-suite: {len(copied) - 1} test binaries and polyrsa in {out}")
EOF
    rm -f "$list"
    du -sh "$dir"
    ;;
run)
    [ -d "$dir" ] || { echo "gpu-suite: no folder $dir" >&2; exit 2; }
    dir=$(cd "$dir" && pwd)
    [ -x "$dir/polyrsa" ] || { echo "gpu-suite: no polyrsa binary in $dir" >&2; exit 2; }
    export POLYRSA_REQUIRE_GPU=1
    export POLYRSA_BIN="$dir/polyrsa"
    export LD_LIBRARY_PATH="${CUDA_LIB:-/usr/local/cuda/lib64}${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
    filter=${FILTER:-::cuda}
    logs=${LOGS:-$dir}
    mkdir -p "$logs" || exit 2
    passed=0 failed=0 binaries=0 broken="" without=""
    for test in "$dir"/*; do
        [ -x "$test" ] && [ -f "$test" ] && [ "$(basename "$test")" != polyrsa ] || continue
        name=$(basename "$test")
        if [ -n "${BINARIES:-}" ] && [[ " $BINARIES " != *" $name "* ]]; then
            continue
        fi
        binaries=$((binaries + 1))
        log="$logs/$name.log"
        if [ "$name" = behaviour ] && [ -z "${FILTER:-}" ]; then
            # the no-behaviour-change fixtures (tests/behaviour.rs): all of them, on the GPU
            POLYRSA_BEHAVIOUR_BACKEND=cuda POLYRSA_BEHAVIOUR_BINARY="$POLYRSA_BIN" \
                "$test" --test-threads=1 "$@" >"$log" 2>&1
        else
            "$test" "$filter" --test-threads=1 "$@" >"$log" 2>&1
        fi
        status=$?
        # libtest's closing line: "test result: ok. 12 passed; 0 failed; ..."
        result=$(grep '^test result:' "$log" | tail -1)
        p=$(sed -n 's/.* \([0-9]*\) passed.*/\1/p' <<<"$result")
        f=$(sed -n 's/.* \([0-9]*\) failed.*/\1/p' <<<"$result")
        passed=$((passed + ${p:-0}))
        failed=$((failed + ${f:-0}))
        if [ "$status" -eq 0 ] && [ "${p:-0}" -eq 0 ]; then
            without="$without $name"
            continue
        fi
        printf '%-14s exit %d: %s passed, %s failed (log: %s)\n' \
            "$name" "$status" "${p:-?}" "${f:-?}" "$log"
        if [ "$status" -ne 0 ]; then
            broken="$broken $name"
            # the failing tests, and the first failure's message (the line after "panicked at")
            grep -E '^test .* FAILED$' "$log" | sed 's/^/    /'
            grep -m1 -A1 'panicked at' "$log" | tail -1 | sed 's/^/    first failure: /'
        fi
    done
    [ -n "$without" ] && echo "no $filter tests in:$without"
    echo "gpu suite ($filter): $passed passed, $failed failed, in $binaries test binaries${broken:+; failing:$broken}"
    [ -z "$broken" ] && [ "$passed" -gt 0 ]
    ;;
*)
    usage
    ;;
esac
