#!/usr/bin/env bash
# Benchmark beltsim against LAMMPS on the paper scene, side by side on one machine.
#
# The same scene runs in both: N discs on a periodic belt of width L = N/10 <d> (N = 200 and
# N = 20000), diameters U[0.5, 1.5] mm, m ~ d^2, Y = 1e3 g<m>/<d>, gamma = gamma_s = 500 1/s,
# no Coulomb friction, rotation frozen, f = 40 Hz, A_z = <d>, alpha = pi/4, dt = 1/(2000 f),
# the belt as an infinitely heavy wall. LAMMPS (serial, one thread, velocity Verlet,
# pair gran/hooke) runs it in the belt frame from tools/lammps/*.in; see scene.in for the unit
# mapping. The script settles one LAMMPS packing per N (not timed), then takes K rounds, each
# a pair at N = 200 and then one at N = 20000, a pair being a timed LAMMPS shaking run, then
# `beltsim bench` (the kernel, Gear 6, on this scene: its rigid-belt cases; the median of its
# repetitions) and a full `beltsim run-one` (settling, 45 + 45 cycles, the default sampling
# and output) in turn, as many times as fit in about 3 s of run-ones (at least once), then the
# kernel once more, and the medians of each: see measure_pair. Both codes shake 10 cycles
# before they are timed, as `beltsim bench` does (the transient's first cycles are cheaper than
# the steady state; see WARM_CYCLES in its source). It prints the medians, their ratios, the
# medians of the pairs' own ratios (of runs minutes apart, not the whole sitting), and a
# physics check at N = 200 (V_x and the mean height above the belt in both codes), and exits
# non-zero where they differ by more than PHYSICS_TOL (default 0.15, relative). Every
# measurement is pinned to CPU 0 when taskset exists.
#
# Usage: tools/bench_lammps.sh [--pairs K] [--quick] [--release]
#   --pairs K  rounds, each a measurement pair at each N (default 3)
#   --quick    smoke run: one pair, short runs, short settling (about 1 minute)
#   --release  build and time the release binary (`cargo build --release`: about 15 minutes on
#              2 cores the first time; its process starts 3 ms sooner than the debug binary's)
# Environment: BELTSIM=/path/to/beltsim skips the build and uses that binary (default:
#   target/debug/beltsim, or target/release/beltsim with --release, under CARGO_TARGET_DIR if
#   set); LMP=/path/to/lmp picks the LAMMPS binary; PHYSICS_TOL=0.15 the physics check's
#   tolerance.
# Installs the Debian package `lammps` when no LAMMPS binary is found (needs root).
# Takes 7 to 13 minutes with the default 3 pairs on one idle core (most of it the three
# N = 20000 run-ones of half a minute to 2 minutes each), plus the build.

set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
LAMMPS_DIR=$ROOT/tools/lammps
SCENE=$ROOT/configs/paper/scenes/default.toml
SPC=2000 # steps per belt cycle, dt = 1/(2000 f)

PAIRS=3
QUICK=0
PROFILE=debug # the cargo profile's folder: debug, or release with --release
PHYSICS_TOL=${PHYSICS_TOL:-0.15} # largest relative difference of V_x and height, see physics_agree

die() {
    echo "bench_lammps: $*" >&2
    exit 1
}

usage() {
    sed -n '/^# Usage/,/^# Takes/p' "$0" | sed 's/^# \{0,1\}//' >&2
    exit "$1"
}

parse_args() {
    while (($#)); do
        case $1 in
        --pairs)
            [[ ${2:-} =~ ^[1-9][0-9]*$ ]] || die "--pairs needs a positive integer"
            PAIRS=$2
            shift 2
            ;;
        --quick)
            QUICK=1
            shift
            ;;
        --release)
            PROFILE=release
            shift
            ;;
        -h | --help) usage 0 ;;
        *) usage 2 ;;
        esac
    done
    if ((QUICK)); then PAIRS=1; fi
    ((BASH_VERSINFO[0] >= 5)) || die "needs bash 5 or newer (its clock, EPOCHREALTIME)"
    [[ $PHYSICS_TOL =~ ^[0-9]*\.?[0-9]+$ ]] || die "PHYSICS_TOL=$PHYSICS_TOL is not a number"
}

# Run a command on one core, one thread.
pinned() {
    if command -v taskset >/dev/null; then
        OMP_NUM_THREADS=1 taskset -c 0 "$@"
    else
        OMP_NUM_THREADS=1 "$@"
    fi
}

# LAMMPS: $LMP, else lmp (Debian's binary) or lmp_serial; apt-get install lammps if none.
find_lammps() {
    if [[ -n ${LMP:-} ]]; then
        [[ -x $LMP ]] || die "LMP=$LMP is not an executable"
        return
    fi
    LMP=$(command -v lmp || command -v lmp_serial || true)
    if [[ -z $LMP ]]; then
        (($(id -u) == 0)) || die "LAMMPS is not installed; run as root or: apt-get install -y lammps"
        echo "installing LAMMPS (apt-get install -y lammps) ..." >&2
        apt-get update -qq >&2 || die "apt-get update failed"
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq lammps >&2 ||
            die "apt-get install lammps failed"
        LMP=$(command -v lmp) || die "the lammps package installed no lmp binary"
    fi
}

find_beltsim() {
    if [[ -n ${BELTSIM:-} ]]; then
        [[ -x $BELTSIM ]] || die "BELTSIM=$BELTSIM is not an executable"
        return
    fi
    local build=(cargo build --locked --quiet)
    [[ $PROFILE = release ]] && build+=(--release)
    echo "building beltsim (${build[*]}) ..." >&2
    (cd "$ROOT" && "${build[@]}") || die "${build[*]} failed"
    local target_dir=${CARGO_TARGET_DIR:-target}
    [[ $target_dir = /* ]] || target_dir=$ROOT/$target_dir
    BELTSIM=$target_dir/$PROFILE/beltsim
}

# lammps INPUT VAR=VALUE...: run tools/lammps/INPUT serially, output on stdout.
lammps() {
    local input=$1 args=() kv
    shift
    for kv in "$@"; do args+=(-var "${kv%%=*}" "${kv#*=}"); done
    pinned "$LMP" -nocite -log none -var lammps_dir "$LAMMPS_DIR" "${args[@]}" \
        -in "$LAMMPS_DIR/$input" </dev/null
}

# json FILE PYTHON-EXPRESSION: evaluate the expression on the parsed file `j`.
json() {
    python3 -c 'import json, sys; j = json.load(open(sys.argv[1])); print(eval(sys.argv[2]))' "$1" "$2"
}

# median: the median of the numbers on stdin, one a line.
median() {
    sort -g | awk '{ v[NR] = $1 } END { print (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2 }'
}

# Whole belt cycles for about TARGET particle-steps at N discs: cycles N TARGET.
cycles_for() {
    awk -v n="$1" -v t="$2" -v spc=$SPC 'BEGIN { c = int(t / (n * spc) + 0.999999); print (c < 1) ? 1 : c }'
}

# settle_lammps N: the settled packing for N discs in $WORK/packed-N.data.
settle_lammps() {
    local n=$1 out
    awk -v n="$n" -v width=$((n / 10)) -v seed=1 -f "$LAMMPS_DIR/packing.awk" >"$WORK/lattice-$n.data"
    out=$(lammps settle.in data="$WORK/lattice-$n.data" out="$WORK/packed-$n.data" \
        settle_max="$SETTLE_MAX_S") || die "LAMMPS settling failed at N = $n"
    LAMMPS_VERSION=$(sed -n 's/^LAMMPS (\(.*\))$/\1/p' <<<"$out" | head -1)
    grep '^SETTLED' <<<"$out" | sed "s/^SETTLED/  LAMMPS N = $n settled:/" >&2
}

# time_lammps N: atom-steps/s of the timed shaking run, from its "Loop time" line.
time_lammps() {
    local n=$1 out
    out=$(lammps shake.in data="$WORK/packed-$n.data" warm="$WARM_CYCLES" measure=0 \
        cycles="$(cycles_for "$n" "$LAMMPS_TARGET")") || die "LAMMPS shaking failed at N = $n"
    grep '^Loop time of' <<<"$out" | tail -1 |
        awk '$10 == "steps" && $13 == "atoms" { print $12 * $9 / $4; ok = 1 } END { exit !ok }' ||
        die "no Loop time line in the LAMMPS output"
}

# time_kernel N: beltsim bench's particle_steps_per_s for rigid-belt-nN-gear6, the paper's
# scene with the belt infinitely heavy, as LAMMPS's wall and the run-ones here have it.
time_kernel() {
    local n=$1
    pinned "$BELTSIM" bench --json "${BENCH_QUICK[@]}" --filter "rigid-belt-n$n-gear6" \
        >"$WORK/bench.json" || die "beltsim bench failed"
    json "$WORK/bench.json" "j[0]['particle_steps_per_s']"
}

# time_run_one N: particle-steps/s of one whole `beltsim run-one` (settling included) over the
# process's wall time, and that time (s). The run stays in $WORK/run-N. The shell pins itself
# (the process inherits it) and reads its own clock, so that the timed span holds the process
# alone: a `taskset` and a `date` process in it were 2-4 ms, up to 0.7% of a run at N = 200.
# Before the run the disk's pending writes are flushed (`sync`, not timed), so that the run's
# own syncs do not wait behind the script's earlier ones (a run-one right after 40 MB of other
# writes spent 23-45 ms outside its steps, against 16-19 ms after a sync).
time_run_one() {
    local n=$1 t0 t1 steps
    if command -v taskset >/dev/null; then
        taskset -p -c 0 "$BASHPID" >/dev/null || die "taskset -p failed"
    fi
    rm -rf "$WORK/run-$n"
    sync
    t0=$EPOCHREALTIME
    OMP_NUM_THREADS=1 "$BELTSIM" run-one "$SCENE" --quiet --out "$WORK/run-$n" \
        --set particles.count="$n" --set box.width_d=$((n / 10)) \
        --set belt.wall_mass=infinite "${RUN_SETS[@]}" >/dev/null ||
        die "beltsim run-one failed"
    t1=$EPOCHREALTIME
    # The clock's decimal separator is the locale's.
    t0=${t0/,/.} t1=${t1/,/.}
    steps=$(json "$WORK/run-$n/result.json" "j['diagnostics']['steps']")
    awk -v n="$n" -v s="$steps" -v a="$t0" -v b="$t1" 'BEGIN { print n * s / (b - a), b - a }'
}

# physics_check: LAMMPS's V_x and mean height above the belt over a 45 + 45 cycle run at
# N = 200, next to beltsim's from the last N = 200 run-one.
physics_check() {
    local out
    out=$(lammps shake.in data="$WORK/packed-200.data" warm="$CHECK_CYCLES" cycles="$CHECK_CYCLES" \
        measure=1) || die "LAMMPS check run failed"
    read -r _ _ LAMMPS_VX _ LAMMPS_HEIGHT <<<"$(grep '^MEASURED' <<<"$out")"
    BELTSIM_VX=$(json "$WORK/run-200/result.json" "j['vx']['mean_m_s']")
    BELTSIM_HEIGHT=$(awk -F, 'NR > 1 { s += $2; m += $1 * $2 } END { print m / s }' \
        "$WORK/run-200/profiles.csv")
}

# measure_pair N K: pair K at N discs: a LAMMPS run, then the kernel and a run-one in turn,
# repeated until RUN_REPEAT_S seconds of run-ones have passed (at least one of each; at N = 200
# four to six of each, at N = 20000, where a run-one lasts a minute or two, one), and the medians
# of the pair's kernels and of its run-ones taken, as `beltsim bench` takes the median of its
# repetitions. Taken in turn, the two are measured in the same seconds: the machine's slow
# spells last seconds to minutes, and a single run-one at N = 200 lasts half a second (in
# sitting AG, with one kernel and one run-one a pair, three run-ones were 0.67x, 0.97x and
# 0.86x their pair's kernel). A last kernel after the last run-one puts a kernel on each side of
# every run-one: at N = 20000 the pair's kernel is then the mean of the one before its run-one and
# the one after (the median of two), so that a drift of the machine over the run-one's minute
# counts on both sides. Appends the medians to LIST_LAMMPS/KERNEL/RUN[N].
measure_pair() {
    local n=$1 k=$2 l b e run rate secs spent=0 kernels=() runs=()
    l=$(time_lammps "$n")
    while :; do
        b=$(time_kernel "$n")
        run=$(time_run_one "$n")
        read -r rate secs <<<"$run"
        kernels+=("$b") runs+=("$rate")
        spent=$(awk -v s="$spent" -v t="$secs" 'BEGIN { print s + t }')
        awk -v s="$spent" -v m="$RUN_REPEAT_S" 'BEGIN { exit !(s < m) }' || break
    done
    kernels+=("$(time_kernel "$n")")
    b=$(printf '%s\n' "${kernels[@]}" | median)
    e=$(printf '%s\n' "${runs[@]}" | median)
    printf '  N = %-6d pair %d: LAMMPS %.4g, beltsim kernel %.4g, beltsim run-one %.4g' \
        "$n" "$k" "$l" "$b" "$e" >&2
    printf ' (medians of %d kernels and %d run-ones in turn)\n' "${#kernels[@]}" "${#runs[@]}" >&2
    LIST_LAMMPS[$n]+=" $l" LIST_KERNEL[$n]+=" $b" LIST_RUN[$n]+=" $e"
}

# median_of WHAT N: the median of the rates in LIST_WHAT[N].
median_of() {
    local -n list="LIST_$1"
    tr ' ' '\n' <<<"${list[$2]# }" | median
}

# measure: PAIRS rounds, each a pair at N = 200 and then one at N = 20000, so that the sizes
# too are measured side by side; sets RATE_LAMMPS/KERNEL/RUN[N] to the medians.
measure() {
    local n k
    for n in 200 20000; do settle_lammps "$n"; done
    for ((k = 1; k <= PAIRS; k++)); do
        for n in 200 20000; do measure_pair "$n" "$k"; done
    done
    for n in 200 20000; do
        RATE_LAMMPS[$n]=$(median_of LAMMPS "$n")
        RATE_KERNEL[$n]=$(median_of KERNEL "$n")
        RATE_RUN[$n]=$(median_of RUN "$n")
    done
}

# pair_ratio A N B M: the median over the pairs of the rate in LIST_A[N] over the one in
# LIST_B[M] (e.g. pair_ratio KERNEL 200 LAMMPS 200).
pair_ratio() {
    local -n over="LIST_$1" under="LIST_$3"
    local a b k
    read -r -a a <<<"${over[$2]}"
    read -r -a b <<<"${under[$4]}"
    for k in "${!a[@]}"; do
        awk -v x="${a[$k]}" -v y="${b[$k]}" 'BEGIN { print x / y }'
    done | median
}

report() {
    local n cpu mode=""
    ((QUICK)) && mode=", --quick"
    cpu=$(sed -n 's/^model name[[:space:]]*: //p' /proc/cpuinfo | head -1)
    echo
    echo "machine: ${cpu:-unknown CPU}, $(nproc) cores (each measurement on one core)"
    echo "LAMMPS:  $LAMMPS_VERSION ($LMP, serial, 1 thread)"
    echo "beltsim: $("$BELTSIM" --version) ($BELTSIM)"
    echo "medians of $PAIRS pair(s)$mode, particle-steps per second:"
    printf '%7s %13s %15s %16s %15s %17s\n' N LAMMPS beltsim-kernel beltsim-run-one \
        kernel/LAMMPS run-one/kernel
    for n in 200 20000; do
        awk -v n="$n" -v l="${RATE_LAMMPS[$n]}" -v k="${RATE_KERNEL[$n]}" -v e="${RATE_RUN[$n]}" \
            'BEGIN { printf "%7d %13.4g %15.4g %16.4g %15.3f %17.3f\n", n, l, k, e, k / l, e / k }'
    done
    awk -v k2="${RATE_KERNEL[200]}" -v k4="${RATE_KERNEL[20000]}" \
        -v e2="${RATE_RUN[200]}" -v e4="${RATE_RUN[20000]}" \
        -v l2="${RATE_LAMMPS[200]}" -v l4="${RATE_LAMMPS[20000]}" 'BEGIN {
        printf "per-particle cost N=20000 / N=200: beltsim kernel %.3f, run-one %.3f, LAMMPS %.3f\n",
            k2 / k4, e2 / e4, l2 / l4 }'
    echo "medians of the pairs' own ratios:"
    printf '  kernel/LAMMPS %.3f (N=200) %.3f (N=20000); run-one/kernel %.3f %.3f\n' \
        "$(pair_ratio KERNEL 200 LAMMPS 200)" "$(pair_ratio KERNEL 20000 LAMMPS 20000)" \
        "$(pair_ratio RUN 200 KERNEL 200)" "$(pair_ratio RUN 20000 KERNEL 20000)"
    printf '  per-particle cost N=20000 / N=200 (round by round): beltsim kernel %.3f, LAMMPS %.3f\n' \
        "$(pair_ratio KERNEL 200 KERNEL 20000)" "$(pair_ratio LAMMPS 200 LAMMPS 20000)"
    echo "physics check, N = 200 ($CHECK_CYCLES + $CHECK_CYCLES cycles in LAMMPS):"
    printf '  V_x (lab frame)             LAMMPS %.4f m/s, beltsim %.4f m/s\n' "$LAMMPS_VX" "$BELTSIM_VX"
    printf '  mean height above the belt  LAMMPS %.3f <d>,  beltsim %.3f <d> (from its profile)\n' \
        "$LAMMPS_HEIGHT" "$BELTSIM_HEIGHT"
}

# physics_agree: fail unless beltsim's V_x and mean height are within PHYSICS_TOL (relative) of
# LAMMPS's: the two codes must run the same physics for their speeds to be compared. In a --quick
# run (5 + 5 cycles from an unsettled bed) beltsim's V_x varies by about 4% between seeds and its
# height by 4%; over 45 + 45 cycles the two codes differ by 1.5% and 4.4%.
physics_agree() {
    awk -v vl="$LAMMPS_VX" -v vb="$BELTSIM_VX" -v hl="$LAMMPS_HEIGHT" -v hb="$BELTSIM_HEIGHT" \
        -v tol="$PHYSICS_TOL" 'BEGIN {
        rv = vb / vl; rh = hb / hl
        ok = vl > 0 && hl > 0 && rv >= 1 - tol && rv <= 1 + tol && rh >= 1 - tol && rh <= 1 + tol
        printf "  beltsim / LAMMPS: V_x %.3f, mean height %.3f (tolerance %g): %s\n", rv, rh, tol,
            ok ? "agree" : "DISAGREE"
        exit !ok }' || die "the two codes disagree on the physics (see the check above)"
}

main() {
    parse_args "$@"
    command -v python3 >/dev/null || die "python3 is needed to read beltsim's JSON"
    find_lammps
    find_beltsim
    if ((QUICK)); then
        SETTLE_MAX_S=0.05 LAMMPS_TARGET=1e7 CHECK_CYCLES=5 WARM_CYCLES=2 RUN_REPEAT_S=0
        BENCH_QUICK=(--quick)
        RUN_SETS=(--set protocol.settle_max_s=0.05 --set protocol.transient_cycles=5
            --set protocol.average_cycles=5)
    else
        SETTLE_MAX_S=5 LAMMPS_TARGET=1e8 CHECK_CYCLES=45 WARM_CYCLES=10 RUN_REPEAT_S=3
        BENCH_QUICK=()
        RUN_SETS=()
    fi
    WORK=$(mktemp -d "${TMPDIR:-/tmp}/bench_lammps.XXXXXX")
    trap 'rm -rf "$WORK"' EXIT
    declare -gA RATE_LAMMPS RATE_KERNEL RATE_RUN LIST_LAMMPS LIST_KERNEL LIST_RUN
    measure
    physics_check
    report
    physics_agree
}

main "$@"
