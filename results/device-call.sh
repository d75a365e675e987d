#!/bin/bash
# The one script that makes polyrsa's device measurements (results/README.md says which
# invocation made, or remakes, each folder). Two halves:
#
#   On the development machine (needs Rust), put the binaries where a device call carries them:
#     bash results/device-call.sh prepare
#         cargo build --release and cargo test --release --no-run; copies target/release/polyrsa
#         to .device-bin/polyrsa and the newest GPU test binaries (target/release/deps/gpu-*,
#         behaviour-*) to .device-bin/tests/, stripped.
#     bash results/device-call.sh prepare-baseline COMMIT [PATCH] [LABEL]
#         builds COMMIT (plus PATCH, applied with `git apply` in a worktree of its own; PATCH is
#         a file or a git object such as 03ece70:results/.../polyrsa-diag.patch) into a target
#         directory of its own (a copied one gave a 6d79a57 binary that crashed) and copies it to
#         .device-bin/polyrsa-LABEL (LABEL defaults to COMMIT).
#
#   On the device machine (no Rust; run from the repository root, carry [".device-bin"]):
#     bash results/device-call.sh NAME [OPTION | STEP]...
#   writes $OUT/NAME.log (everything printed, as it goes) and, at the end or when cut short,
#   $OUT/NAME.tgz (the folder NAME/ of logs, results.json files and bench folders; packing
#   files and results.json over 4 MiB left out). Two files: the device returns at most 8.
#
# OPTIONS apply to the steps after them:
#   --bin LABEL='[VAR=VALUE ...] PATH [FLAGS ...]'  a binary to measure, under LABEL (letters,
#        digits, . _ -). VAR=VALUE words are its environment (POLYRSA_TRACE=1, POLYRSA_PINNED=1,
#        CUDA_MODULE_LOADING=EAGER...); FLAGS follow the subcommand of every run and bench of it
#        (--pipeline thesis, --precision f32, --voxel-cap N). --backend cuda is added unless
#        FLAGS name a --backend. Flags are split at spaces: values cannot hold one.
#   --use LABEL,LABEL   the binaries the following steps run, in this order (default: all, in
#        the order of --bin). Runs are interleaved: each repeat runs every binary once.
#   --repeat N          each configuration N times per binary (default 1)
#   --seeds S,S|none    run steps run each configuration with each --seed S (default none: no --seed)
#   --timeout S         the most seconds one command may take (default 120)
#   --limit S           the whole call's seconds (default 590); a command gets at most what is
#        left, and is skipped (said in the log) when less than 3 s are left
#   --check PROBES      after each run, `polyrsa check OUT --probes PROBES` (0: no check, default)
#   --analyze           after each run, `polyrsa analyze OUT` into the archive
#   --build-root DIR    where the test binaries were built (their CARGO_BIN_EXE_polyrsa and
#        CARGO_MANIFEST_DIR point there): linked to this checkout before the tests run
#   --no-warm           no untimed warm-up run (world 10) before a binary's first step
#   --parse-only        check the command line (binaries there, steps known) and stop: try a
#        call here, with the binaries in place, before it spends device time
#
# STEPS:
#   equivalence[=DIR,DIR]  every GPU test binary (gpu-*, behaviour-*, test-gpu) in the folders
#        (default .device-bin/tests,target/release/deps), each once by content, with
#        POLYRSA_REQUIRE_GPU=1 POLYRSA_BEHAVIOUR_BACKEND=cuda and --include-ignored: CPU == GPU
#        bit for bit, --devices 0,0 and whatever else the suite holds
#   run[=CONF;CONF...]  `run --quiet` with each CONF's flags (none: the thesis case, 75^2 cells,
#        K 4096, T 0.9); per run: rc, wall clock, total_time, iterations, shapes, stage sums,
#        POLYRSA_TRACE phases, the last line printed; results.json kept under runs/; then which
#        binaries made byte-identical packing files
#   bench=SUB FLAGS     `bench SUB FLAGS --out ...` (sizes, sweep, scale); sweeps of several
#        binaries are compared with the first one's (per-configuration time ratios, stage sums)
#   scan[=SEED[:SHAPE:WORLD:N,...]]  default packings of every builtin shape (N of each, seeds
#        from SEED, default 5000; --max-seconds 30), looking for stalls: outliers are packings
#        not saturated or past twice the median peak voxel count
#   probes              start-up outside polyrsa: probes/module_load.c (cuInit, context, PTX and
#        CUBIN load, with and without the driver's JIT cache) on the cached kernels, and the
#        wall clock of `polyrsa --help`
#   profile=TOOL CONF   one run of CONF under ncu (kernel times), nsys (--stats) or strace (file
#        opens with relative times), each binary
#   copies              the host's pageable and pinned copy speed, 144 MiB each way (PyTorch)
#
# Example, the comparison issue 22 asks for (old and new binary, one card, one call):
#   bash results/device-call.sh issue22 --bin old=.device-bin/polyrsa-03ece70 \
#     --bin new=.device-bin/polyrsa equivalence \
#     'bench=scale --pipeline device --worlds 100,1000,3162 --trials 3'
export LD_LIBRARY_PATH=/usr/local/cuda/lib64${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
export POLYRSA_CACHE_DIR=${POLYRSA_CACHE_DIR:-/tmp/polyrsa-cache}

die() { echo "device-call.sh: $*" >&2; exit 2; }
usage() { sed -n '2,/^export /p' "$0" | sed '$d; s/^# \{0,1\}//'; }

# ---------------------------------------------------------------- development machine half --
strip_quietly() { strip "$@" 2> /dev/null || echo "strip failed on $*: carried unstripped"; }

prepare() {
    local cargo=${CARGO:-cargo} prefix newest
    $cargo build --release || die "prepare: cargo build --release failed"
    $cargo test --release --no-run || die "prepare: cargo test --release --no-run failed"
    mkdir -p .device-bin/tests
    cp target/release/polyrsa .device-bin/polyrsa || die "prepare: no target/release/polyrsa"
    for prefix in gpu behaviour; do
        # cargo keeps older builds of a test beside the newest: carry the newest only
        newest=$(find target/release/deps -maxdepth 1 -type f -perm -u+x -name "$prefix-*" \
            ! -name '*.d' -printf '%T@ %p\n' | sort -rn | head -1 | cut -d' ' -f2-)
        if [ -n "$newest" ]; then cp "$newest" .device-bin/tests/; else echo "prepare: no $prefix-* test binary"; fi
    done
    strip_quietly .device-bin/polyrsa .device-bin/tests/*
    ls -l .device-bin .device-bin/tests
}

prepare_baseline() {
    local commit=${1:?prepare-baseline: COMMIT missing} patch=${2:-} label=${3:-$1}
    local cargo=${CARGO:-cargo} tree=/tmp/polyrsa-baseline-$label
    local target=/tmp/polyrsa-baseline-$label-target
    [[ $label =~ ^[A-Za-z0-9._-]+$ ]] || die "prepare-baseline: LABEL '$label' may hold letters, digits, . _ - only"
    git rev-parse --verify --quiet "$commit^{commit}" > /dev/null || die "prepare-baseline: '$commit' is no commit here"
    git worktree remove --force "$tree" 2> /dev/null
    git worktree add --detach "$tree" "$commit" || die "prepare-baseline: git worktree add $tree failed"
    if [ -n "$patch" ]; then
        if [ -f "$patch" ]; then
            git -C "$tree" apply "$(realpath "$patch")" || die "prepare-baseline: $patch does not apply to $commit"
        else
            git show "$patch" > "$tree.patch" || die "prepare-baseline: PATCH '$patch' is neither a file nor a git object"
            git -C "$tree" apply "$tree.patch" || die "prepare-baseline: $patch does not apply to $commit"
        fi
    fi
    (cd "$tree" && CARGO_TARGET_DIR=$target $cargo build --release) || die "prepare-baseline: the build of $commit failed"
    mkdir -p .device-bin
    cp "$target/release/polyrsa" ".device-bin/polyrsa-$label" || die "prepare-baseline: no binary in $target/release"
    strip_quietly ".device-bin/polyrsa-$label"
    git worktree remove --force "$tree"
    echo ".device-bin/polyrsa-$label: $commit${patch:+ + $patch}"
}

case ${1:-} in
    '' | -h | --help) usage; exit 0 ;;
    prepare) prepare; exit ;;
    prepare-baseline) shift; prepare_baseline "$@"; exit ;;
esac

# ---------------------------------------------------------------------- device machine half --
NAME=$1; shift
CALL_ARGS=("$@")
[[ $NAME =~ ^[A-Za-z0-9._-]+$ ]] || die "NAME '$NAME' may hold letters, digits, . _ - only (it names the files in \$OUT)"

declare -A BIN_PATH BIN_ENV BIN_FLAGS WARMED
LABELS=()
PLAN=()
is_count() { [[ $1 =~ ^[0-9]+$ ]]; }

# Read the whole command line first, so a mistake stops the call before it spends device time.
while [ $# -gt 0 ]; do
    arg=$1; shift
    case $arg in
        --bin | --use | --repeat | --seeds | --timeout | --limit | --check | --build-root)
            [ $# -gt 0 ] || die "$arg needs a value"
            value=$1; shift
            case $arg in
                --bin)
                    label=${value%%=*}; spec=${value#*=}
                    [[ $value == *=* && $label =~ ^[A-Za-z0-9._-]+$ ]] || die "--bin '$value': want LABEL=PATH [FLAGS], LABEL of letters, digits, . _ -"
                    [ -z "${BIN_PATH[$label]+set}" ] || die "--bin: label '$label' given twice"
                    read -ra words <<< "$spec"
                    env_words=()
                    while [ ${#words[@]} -gt 0 ] && [[ ${words[0]} =~ ^[A-Za-z_][A-Za-z0-9_]*= ]]; do env_words+=("${words[0]}"); words=("${words[@]:1}"); done
                    [ ${#words[@]} -gt 0 ] || die "--bin $label: no binary path"
                    [ -x "${words[0]}" ] || die "--bin $label: ${words[0]} is not an executable file here (carried?)"
                    BIN_PATH[$label]=${words[0]}; BIN_ENV[$label]=${env_words[*]}; BIN_FLAGS[$label]=${words[*]:1}
                    LABELS+=("$label") ;;
                --use)
                    IFS=, read -ra used <<< "$value"
                    [ ${#used[@]} -gt 0 ] || die "--use: no label"
                    for label in "${used[@]}"; do [ -n "${BIN_PATH[$label]+set}" ] || die "--use: no --bin named '$label' before it"; done ;;
                --repeat | --timeout | --check) is_count "$value" || die "$arg '$value': want a whole number" ;;
                --limit) is_count "$value" || die "--limit '$value': want whole seconds"
                    [ ${#PLAN[@]} -eq 0 ] || die "--limit applies to the whole call: give it before any step" ;;
                --seeds) [[ $value =~ ^([0-9]+(,[0-9]+)*|none)$ ]] || die "--seeds '$value': want S,S,... (whole numbers) or none" ;;
            esac
            PLAN+=("$arg" "$value") ;;
        --analyze | --no-warm) PLAN+=("$arg" "") ;;
        --parse-only) PARSE_ONLY=1 ;;
        equivalence | equivalence=* | run | run=* | bench=* | scan | scan=* | probes | profile=* | copies)
            step=${arg%%=*}
            if [[ $step != equivalence && $step != probes && $step != copies && ${#LABELS[@]} -eq 0 ]]; then die "$arg: no --bin before it"; fi
            if [ "$step" = bench ]; then
                read -ra words <<< "${arg#bench=}"; [[ ${words[0]:-} =~ ^(sizes|sweep|scale)$ ]] || die "$arg: want bench=sizes|sweep|scale [FLAGS]"
            fi
            if [ "$step" = profile ]; then
                read -ra words <<< "${arg#profile=}"; [[ ${words[0]:-} =~ ^(ncu|nsys|strace)$ ]] || die "$arg: want profile=ncu|nsys|strace [RUN FLAGS]"
            fi
            if [ "$step" = scan ] && [[ $arg == scan=* ]]; then
                [[ ${arg#scan=} =~ ^[0-9]+(:[A-Za-z0-9_]+:[0-9]+:[0-9]+(,[A-Za-z0-9_]+:[0-9]+:[0-9]+)*)?$ ]] || die "$arg: want scan=SEED[:SHAPE:WORLD:N,...]"
            fi
            PLAN+=("step" "$arg") ;;
        -h | --help) usage; exit 0 ;;
        *) die "unknown option or step '$arg' (bash results/device-call.sh --help)" ;;
    esac
done
[ ${#PLAN[@]} -gt 0 ] || die "nothing to do: give --bin and steps (bash results/device-call.sh --help)"
if [ -n "${PARSE_ONLY:-}" ]; then echo "device-call.sh $NAME: the command line reads well (${#LABELS[@]} binaries, $((${#PLAN[@]} / 2)) options and steps)"; exit 0; fi

LIMIT=590; RESERVE=10; TIMEOUT=120; REPEAT=1; SEEDS=""; CHECK=0; ANALYZE=""; WARM=1; BUILD_ROOT=""
USE=()
for ((i = 0; i < ${#PLAN[@]}; i += 2)); do [ "${PLAN[i]}" = --limit ] && LIMIT=${PLAN[i + 1]}; done
START=$(date +%s)
OUT=${OUT:-out/device-call}
R=/tmp/device-call/$NAME; WORK=/tmp/device-call-work/$NAME
rm -rf "$R" "$WORK"; mkdir -p "$R/runs" "$R/logs" "$WORK" "$OUT" || die "cannot make $R, $WORK and $OUT"
exec > >(tee "$OUT/$NAME.log") 2>&1

pack() {
    # packing files and the largest results.json (a sweep's or scale's, hundreds of runs) stay
    # behind: the archive must come back, and runs.csv holds the bench rows
    find "$R" -name 'packing*.csv' -delete
    find "$R" -name results.json -size +4M -printf 'left out of the archive: %p (%s bytes)\n' -delete
    echo "total $(($(date +%s) - START)) s"
    cp "$OUT/$NAME.log" "$R/call.log" 2> /dev/null
    tar czf "$OUT/$NAME.tgz" -C "$(dirname "$R")" "$NAME" && echo "$OUT/$NAME.tgz: $(du -k "$OUT/$NAME.tgz" | cut -f1) KiB"
}
trap pack EXIT
trap 'exit 143' TERM INT

left_s() { echo $((LIMIT - ($(date +%s) - START) - RESERVE)); }
# bounded CMD...: runs CMD under timeout (--timeout, cut to what the call has left); sets RC
# and WALL_MS; RC 125 and a log line when it was skipped for want of time
bounded() {
    local cap=$TIMEOUT left s
    left=$(left_s)
    if [ "$left" -lt 3 ]; then RC=125; WALL_MS=0; echo "skipped, out of time: $*" >&2; return 125; fi
    [ "$cap" -gt "$left" ] && cap=$left
    s=$(date +%s%N)
    timeout "$cap" "$@"
    RC=$?
    WALL_MS=$((($(date +%s%N) - s) / 1000000))
    return $RC
}
# command LABEL SUBCOMMAND-WORDS... -- ARGS...: the argument vector that runs LABEL's binary
command_of() {
    local label=$1 flags env_words sub=()
    shift
    while [ $# -gt 0 ] && [ "$1" != -- ]; do sub+=("$1"); shift; done
    shift
    read -ra flags <<< "${BIN_FLAGS[$label]}"
    read -ra env_words <<< "${BIN_ENV[$label]}"
    CMD=(env "${env_words[@]}" "${BIN_PATH[$label]}" "${sub[@]}")
    [[ " ${flags[*]} $* " == *" --backend "* ]] || CMD+=(--backend cuda)
    CMD+=("${flags[@]}" "$@")
}
# plain_command LABEL ARGS...: the binary with its environment only (check, analyze and --help
# take no run flags and no --backend)
plain_command() {
    local label=$1 env_words
    shift
    read -ra env_words <<< "${BIN_ENV[$label]}"
    CMD=(env "${env_words[@]}" "${BIN_PATH[$label]}" "$@")
}
labels_in_use() { if [ ${#USE[@]} -gt 0 ]; then printf '%s\n' "${USE[@]}"; else printf '%s\n' "${LABELS[@]}"; fi; }
warm() {
    local label=$1
    # once per binary file and precision: the NVRTC cache entry belongs to the binary's kernels
    # in one precision, not to its other flags
    local key
    key="${BIN_PATH[$label]} $(grep -o -- '--precision [a-z0-9]*' <<< "${BIN_FLAGS[$label]}")"
    [ -n "$WARM" ] && [ -z "${WARMED[$key]:-}" ] || return 0
    WARMED[$key]=1
    rm -rf "$WORK/warm-$label"
    command_of "$label" run -- --world 10 --quiet --out "$WORK/warm-$label"
    bounded "${CMD[@]}" > "$R/logs/warm-$label.log" 2>&1
    echo "warm-up of $label (untimed for the steps; its wall includes an NVRTC compile when uncached): rc=$RC wall $WALL_MS ms"
}
phases() { grep -o 'trace [0-9.]* ms [a-z ]*' "$1" | sed 's/trace //' | tr '\n' ';'; }

SUMMARY_PY='
import json, sys
STAGES = ["generation", "reject_vs_existing", "reject_vs_new", "split_voxels", "reject_voxels"]
try:
    runs = json.load(open(sys.argv[1]))["runs"]
    if len(runs) == 1:
        s, its = runs[0]["summary"], runs[0].get("iterations", [])
        sums = ", ".join("%s %.2f" % (st, 1e3 * sum(it.get("timers", {}).get(st, 0) for it in its)) for st in STAGES)
        state = "saturated" if s.get("saturated") else "NOT saturated (%s)" % s.get("stop", "?")
        print("total_time %.6g s, %s iterations, %s shapes, %s; stage sums ms: %s" % (
            s["total_time"], s.get("iterations", len(its)), s.get("fig_num", "?"), state, sums))
    else:
        t = sorted(r["summary"]["total_time"] for r in runs)
        print("%d packings, %d saturated, total_time median %.6g s, max %.6g s" % (
            len(runs), sum(bool(r["summary"].get("saturated")) for r in runs), t[len(t) // 2], t[-1]))
except Exception as e:
    print("no summary (%s: %s)" % (type(e).__name__, e))
'

# --- equivalence: the GPU test suite --------------------------------------------------------
step_equivalence() {
    local dirs found=() seen=" " f sum name candidates
    IFS=, read -ra dirs <<< "${1:-.device-bin/tests,target/release/deps}"
    if [ -n "$BUILD_ROOT" ] && [ ! -e "$BUILD_ROOT" ]; then
        mkdir -p "$(dirname "$BUILD_ROOT")" && ln -s "$PWD" "$BUILD_ROOT" && echo "linked $BUILD_ROOT -> $PWD (the tests' build paths)"
    fi
    mapfile -t candidates < <(find "${dirs[@]}" -maxdepth 1 -type f -perm -u+x \( -name 'gpu-*' -o -name 'behaviour-*' -o -name test-gpu \) ! -name '*.d' 2> /dev/null | sort)
    for f in "${candidates[@]}"; do
        sum=$(cksum < "$f" | cut -d' ' -f1)
        [[ $seen == *" $sum "* ]] && continue
        seen+="$sum "; found+=("$f")
    done
    if [ ${#found[@]} -eq 0 ]; then echo "equivalence: FAILED, no GPU test binary in ${dirs[*]}"; FAILURES+=("equivalence: no test binary"); return; fi
    for f in "${found[@]}"; do
        name=$(basename "$f")
        POLYRSA_REQUIRE_GPU=1 POLYRSA_BEHAVIOUR_BACKEND=cuda bounded "$f" --include-ignored > "$R/tests-$name.log" 2>&1
        echo "equivalence, $f: rc=$RC wall $WALL_MS ms; $(grep -E '^test result|panicked' "$R/tests-$name.log" | tail -3 | tr '\n' ' ')"
        [ "$RC" = 0 ] || FAILURES+=("equivalence: $name rc=$RC")
    done
}

# --- run: packings, timed, compared -----------------------------------------------------------
RUN_SERIAL=0
step_run() {
    local confs conf conf_words extra i seed seed_text label out log key labels stem groups
    local -A group_of
    IFS=';' read -ra confs <<< "$1"
    [ ${#confs[@]} -gt 0 ] || confs=("")
    mapfile -t labels < <(labels_in_use)
    for label in "${labels[@]}"; do warm "$label"; done
    for conf in "${confs[@]}"; do
        read -ra conf_words <<< "$conf"
        for ((i = 1; i <= REPEAT; i++)); do
            for seed in ${SEEDS:-none}; do
                RUN_SERIAL=$((RUN_SERIAL + 1))
                group_of=()
                seed_text=""; [ "$seed" = none ] || seed_text=" --seed $seed"
                for label in "${labels[@]}"; do
                    out=$WORK/run-$label; rm -rf "$out"
                    stem=$(printf 'run%03d-%s' "$RUN_SERIAL" "$label"); log=$R/logs/$stem.log
                    extra=("${conf_words[@]}")
                    [ "$seed" = none ] || extra+=(--seed "$seed")
                    command_of "$label" run -- "${extra[@]}" --quiet --out "$out"
                    bounded "${CMD[@]}" > "$log" 2>&1
                    echo "run $RUN_SERIAL [${conf:-thesis case}$seed_text] #$i $label: rc=$RC wall $WALL_MS ms; $(python3 -c "$SUMMARY_PY" "$out/results.json"); last line: $(grep -v '^trace' "$log" | tail -1)${BIN_ENV[$label]:+; phases: $(phases "$log")}"
                    [ -f "$out/results.json" ] && cp "$out/results.json" "$R/runs/$stem.json"
                    ls -l "$out" >> "$log" 2>&1
                    if [ "$CHECK" -gt 0 ] && [ -f "$out/results.json" ]; then
                        plain_command "$label" check "$out" --probes "$CHECK"
                        bounded "${CMD[@]}" > "$R/logs/$stem-check.log" 2>&1
                        echo "  check --probes $CHECK: rc=$RC $(grep -v "^trace" "$R/logs/$stem-check.log" | tail -2 | tr '\n' ' ')"
                    fi
                    if [ -n "$ANALYZE" ] && [ -f "$out/results.json" ]; then
                        plain_command "$label" analyze "$out" --out "$R/analyze-$stem"
                        bounded "${CMD[@]}" > "$R/logs/$stem-analyze.log" 2>&1
                        echo "  analyze: rc=$RC wall $WALL_MS ms; $(tail -2 "$R/logs/$stem-analyze.log" | tr '\n' ' ')"
                    fi
                    if compgen -G "$out/packing*.csv" > /dev/null; then
                        key=$(cat "$out"/packing*.csv | cksum | tr ' ' _)
                        group_of[$key]="${group_of[$key]:-}${group_of[$key]:+ = }$label"
                    fi
                done
                if [ ${#labels[@]} -gt 1 ]; then
                    groups=""
                    for key in "${!group_of[@]}"; do groups+="[${group_of[$key]}] "; done
                    echo "  byte-identical packing files: ${groups:-none written}"
                fi
            done
        done
    done
}

# --- bench ------------------------------------------------------------------------------------
COMPARE_SWEEPS_PY='
import csv, statistics, sys
STAGES = ["generation", "reject_vs_existing", "reject_vs_new", "split_voxels", "reject_voxels"]
def mean_seconds(runs):
    out = {}
    for r in runs:
        out.setdefault((int(r["world"]), r["added"], r["threshold"]), []).append(float(r["seconds"]))
    return {k: statistics.mean(v) for k, v in out.items()}
def summary(label, keys, old, new):
    r = sorted(new[k] / old[k] for k in keys)
    print("%s: median %.3f, min %.3f, max %.3f, slower in %d of %d, sum %.2f s against %.2f s" % (
        label, r[len(r) // 2], r[0], r[-1], sum(x > 1 for x in r), len(r),
        sum(new[k] for k in keys), sum(old[k] for k in keys)))
try:
    runs = [list(csv.DictReader(open(path))) for path in sys.argv[1:3]]
    old, new = (mean_seconds(r) for r in runs)
    common = sorted(set(old) & set(new))
    summary("%s / %s, %d configurations" % (sys.argv[2], sys.argv[1], len(common)), common, old, new)
    for w in sorted({k[0] for k in common}):
        summary("  world %d" % w, [k for k in common if k[0] == w], old, new)
    for path, rows in zip(sys.argv[1:3], runs):
        sums = ", ".join("%s %.2f s" % (st, sum(float(r[st]) for r in rows)) for st in STAGES if st in rows[0])
        print("stage sums, %s: %s; iterations %d" % (path, sums, sum(int(r["iterations"]) for r in rows)))
except Exception as e:
    print("sweep comparison failed: %s: %s" % (type(e).__name__, e))
'
step_bench() {
    local words sub label i out labels suffix
    read -ra words <<< "$1"; sub=${words[0]}
    mapfile -t labels < <(labels_in_use)
    for label in "${labels[@]}"; do warm "$label"; done
    for ((i = 1; i <= REPEAT; i++)); do
        for label in "${labels[@]}"; do
            suffix=""; [ "$REPEAT" -gt 1 ] && suffix=-$i
            out=$R/bench-$sub-$label$suffix
            rm -rf "$out"
            command_of "$label" bench "$sub" -- "${words[@]:1}" --out "$out"
            bounded "${CMD[@]}" > "$out.log" 2>&1
            echo "bench $sub ${words[*]:1} #$i $label: rc=$RC wall $WALL_MS ms"
            tail -n 3 "$out.log" | sed 's/^/  /'
        done
        if [ "$sub" = sweep ]; then
            for label in "${labels[@]:1}"; do
                python3 -c "$COMPARE_SWEEPS_PY" "$R/bench-$sub-${labels[0]}$suffix/runs.csv" "$R/bench-$sub-$label$suffix/runs.csv" 2>&1 | sed "s|$R/||g"
            done
        fi
    done
}

# --- scan: stalls among default packings -----------------------------------------------------
SCAN_PY='
import json, glob, statistics, sys
for f in sorted(glob.glob(sys.argv[1] + "/*/results.json")):
    runs = json.load(open(f))["runs"]
    peaks = [max(i["data"]["voxel_num"] for i in r["iterations"]) for r in runs]
    med = statistics.median(peaks)
    bad = [(r["configuration"]["seed"], p, r["summary"].get("saturated")) for r, p in zip(runs, peaks) if p > 2 * med or not r["summary"].get("saturated")]
    times = sorted(r["summary"]["total_time"] for r in runs)
    c = runs[0]["configuration"]
    print(f.split("/")[-2], "world", c["cell_num_world_size"][0], "packings", len(runs), "saturated", sum(1 for r in runs if r["summary"].get("saturated")),
          "median peak", med, "max peak", max(peaks), "median s %.4f max s %.4f" % (times[len(times) // 2], times[-1]), "outliers (seed, peak, saturated)", bad[:10])
'
step_scan() {
    local value=${1:-5000} seed shapes s shape world n label dir labels
    seed=${value%%:*}
    shapes="disk:20:1000 dimer_x01:20:1000 dimer_x05:20:1000 dimer_x09:20:1000 config1:20:1000 config2:20:1000 config4:20:1000 config5:20:1000 config3:15:200 config6:15:200 config7:15:200 fibrinogen:10:200"
    [[ $value == *:* ]] && shapes=${value#*:} && shapes=${shapes//,/ }
    mapfile -t labels < <(labels_in_use)
    for label in "${labels[@]}"; do
        warm "$label"; dir=$WORK/scan-$label; rm -rf "$dir"; mkdir -p "$dir"
        for s in $shapes; do
            IFS=: read -r shape world n <<< "$s"
            command_of "$label" run -- --shape "$shape" --world "$world" --collectors "$n" --seed "$seed" --max-seconds 30 --quiet --out "$dir/$shape"
            bounded "${CMD[@]}" > "$R/logs/scan-$label-$shape.log" 2>&1
            echo "scan $label $shape ${world}^2 x $n from seed $seed: rc=$RC wall $WALL_MS ms"
        done
        python3 -c "$SCAN_PY" "$dir" 2>&1 | tee "$R/scan-$label.txt"
        rm -rf "$dir"
    done
}

# --- probes: start-up outside polyrsa --------------------------------------------------------
step_probes() {
    local entry label s i
    label=$(labels_in_use | head -1)
    echo "HOME=$HOME CUDA_CACHE_DISABLE=${CUDA_CACHE_DISABLE:-unset} CUDA_CACHE_PATH=${CUDA_CACHE_PATH:-unset}; $(du -sh "$HOME/.nv/ComputeCache" 2>&1)"
    [ -n "$label" ] && warm "$label"
    entry=$(find "$POLYRSA_CACHE_DIR" -maxdepth 1 -name 'kernels-*.ptx' 2> /dev/null | head -1)
    if [ -z "$entry" ]; then echo "probes: no cached kernels in $POLYRSA_CACHE_DIR (run a binary first)"; return; fi
    python3 -c '
import sys; d = open(sys.argv[1], "rb").read(); i = d.index(b"ptx-fnv1a64 "); j = d.index(b"\n", i)
open(sys.argv[2], "wb").write(d[j + 1:])' "$entry" "$WORK/k.ptx" || { echo "probes: could not read $entry"; return; }
    /usr/local/cuda/bin/ptxas -arch=sm_90 -o "$WORK/k.cubin" "$WORK/k.ptx" 2>&1 | tail -2
    /usr/local/cuda/bin/nvcc -o "$WORK/module_load" results/h100-device-pipeline/probes/module_load.c -lcuda 2>&1 | tail -2
    if [ -x "$WORK/module_load" ]; then
        for i in 1 2 3; do bounded "$WORK/module_load" "$WORK/k.ptx" "$WORK/k.cubin"; done
        echo "with CUDA_CACHE_DISABLE=1:"
        for i in 1 2; do CUDA_CACHE_DISABLE=1 bounded "$WORK/module_load" "$WORK/k.ptx" "$WORK/k.cubin"; done
    fi
    if [ -n "$label" ]; then
        plain_command "$label" --help
        s=$(date +%s%N); "${CMD[@]}" > /dev/null
        echo "$label --help: wall $((($(date +%s%N) - s) / 1000000)) ms"
    fi
}

# --- profile: one run under a profiler ---------------------------------------------------------
NCU_PY='
import csv, collections, sys
lines = [l for l in open(sys.argv[1]) if l.startswith("\"")]
t = collections.defaultdict(list)
for r in csv.DictReader(lines):
    if r.get("Metric Name") == "gpu__time_duration.sum":
        v = float(r["Metric Value"].replace(",", "")); u = r["Metric Unit"]
        t[r["Kernel Name"].split("(")[0]].append(v * {"nsecond": 1e-3, "usecond": 1, "msecond": 1e3}.get(u, 1))
for k, v in sorted(t.items()): print(k, "launches", len(v), "sum %.1f us" % sum(v), "max %.1f us" % max(v))
'
step_profile() {
    local words tool path label out labels
    read -ra words <<< "$1"; tool=${words[0]}
    case $tool in
        ncu) path=$(command -v ncu || find /usr/local/cuda/bin /opt/nvidia/nsight-compute -name ncu -type f 2> /dev/null | head -1) ;;
        nsys) path=$(command -v nsys || find /usr/local/cuda/bin -name nsys -type f 2> /dev/null | head -1) ;;
        strace) path=$(command -v strace) ;;
    esac
    if [ -z "$path" ]; then echo "profile: no $tool on this machine"; return; fi
    mapfile -t labels < <(labels_in_use)
    for label in "${labels[@]}"; do
        warm "$label"; out=$WORK/profile-$label; rm -rf "$out"
        command_of "$label" run -- "${words[@]:1}" --quiet --out "$out"
        case $tool in
            ncu) bounded "$path" --clock-control none --metrics gpu__time_duration.sum --csv "${CMD[@]}" > "$R/ncu-$label.csv" 2> "$R/logs/ncu-$label.err"
                echo "ncu $label: rc=$RC wall $WALL_MS ms"; python3 -c "$NCU_PY" "$R/ncu-$label.csv" 2>&1 | sed 's/^/  /' ;;
            nsys) bounded "$path" profile --stats=true -o "$WORK/nsys-$label" --force-overwrite true "${CMD[@]}" > "$R/nsys-$label.txt" 2>&1
                echo "nsys $label: rc=$RC wall $WALL_MS ms (stats in nsys-$label.txt)" ;;
            strace) bounded "$path" -f -r -e trace=openat,execve -o "$R/strace-$label.txt" "${CMD[@]}" > /dev/null 2>&1
                echo "strace $label: rc=$RC wall $WALL_MS ms; file opens more than 5 ms after the line before:"
                grep -v ENOENT "$R/strace-$label.txt" | awk '$2 > 0.005' | head -40 | sed 's/^/  /' ;;
        esac
    done
}

# --- copies: the host's copy speed -------------------------------------------------------------
step_copies() {
    python3 - << 'PY' 2>&1 | tail -6
import time
try:
    import torch
except ImportError:
    raise SystemExit("copies: no PyTorch on this machine")
n = 144 << 20
d = torch.empty(n, dtype=torch.uint8, device="cuda")
for pinned in (False, True):
    h = torch.empty(n, dtype=torch.uint8, pin_memory=pinned)
    for name, f in (("d2h", lambda: h.copy_(d)), ("h2d", lambda: d.copy_(h))):
        f(); torch.cuda.synchronize()
        t = time.perf_counter()
        for _ in range(5): f()
        torch.cuda.synchronize()
        print(f"{'pinned' if pinned else 'pageable'} {name} 144 MiB: {5 * n / (time.perf_counter() - t) / 1e9:.1f} GB/s")
PY
}

# ------------------------------------------------------------------------------------- the call
FAILURES=()
{
    echo "call $NAME: ${CALL_ARGS[*]}"
    if command -v nvidia-smi > /dev/null; then
        nvidia-smi --query-gpu=name,driver_version,persistence_mode,memory.total --format=csv,noheader 2>&1
    else
        echo "no nvidia-smi: no GPU here"
    fi
    echo "host: $(nproc) cores, $(uname -srm)"
    for label in "${LABELS[@]}"; do
        echo "bin $label: ${BIN_ENV[$label]:+${BIN_ENV[$label]} }${BIN_PATH[$label]} ${BIN_FLAGS[$label]} (sha256 $(sha256sum < "${BIN_PATH[$label]}" | cut -c1-16), $("${BIN_PATH[$label]}" --version 2>&1 | head -1))"
    done
} | tee "$R/device.txt"
for ((p = 0; p < ${#PLAN[@]}; p += 2)); do
    kind=${PLAN[p]}; value=${PLAN[p + 1]}
    case $kind in
        --use) IFS=, read -ra USE <<< "$value" ;;
        --repeat) REPEAT=$value ;;
        --seeds) SEEDS=${value//,/ }; [ "$SEEDS" = none ] && SEEDS="" ;;
        --timeout) TIMEOUT=$value ;;
        --check) CHECK=$value ;;
        --analyze) ANALYZE=1 ;;
        --no-warm) WARM="" ;;
        --build-root) BUILD_ROOT=$value ;;
        --bin | --limit) ;;
        step)
            echo "=== $value (${USE[*]:-all binaries}; repeat $REPEAT${SEEDS:+; seeds $SEEDS}; $(left_s) s left)"
            case $value in
                equivalence) step_equivalence "" ;;
                equivalence=*) step_equivalence "${value#equivalence=}" ;;
                run) step_run "" ;;
                run=*) step_run "${value#run=}" ;;
                bench=*) step_bench "${value#bench=}" ;;
                scan) step_scan "" ;;
                scan=*) step_scan "${value#scan=}" ;;
                probes) step_probes ;;
                profile=*) step_profile "${value#profile=}" ;;
                copies) step_copies ;;
            esac ;;
    esac
done
if [ ${#FAILURES[@]} -gt 0 ]; then printf 'FAILED: %s\n' "${FAILURES[@]}"; exit 1; fi
