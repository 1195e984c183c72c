#!/usr/bin/env bash
# The tests beside CPU hogs, as on a shared CI host: what docs/testing.md reports.
#
# Usage (from the repository, with its .venv):
#   bench/tests_under_load.sh [-r RUNS] [-k HOGS] [-d DOMAINS] [-w] [-o LOG]
#     -r RUNS     runs, one after the other (default 3)
#     -k HOGS     CPU hogs (`python3 -c 'while True: pass'`) beside every run (default 4)
#     -d DOMAINS  comma-separated ROS domain ids: one copy of the tests per domain, all at
#                 once (default 48,49: two copies, as two CI jobs on one host)
#     -w          the README's whole test command (`.venv/bin/python -m pytest`) instead
#                 of the node tests (test/*/nodes/)
#     -o LOG      directory of the copies' pytest output (default: a new temporary one)
#
# Prints per run and copy the pytest summary line and the wall time, and per run the
# 1-minute load average sampled every 5 s (mean and max) and the date. The hogs are
# ended by their pids on any exit (trap), never by name. Exit status: 0 if every copy of
# every run passed.
set -u

runs=3
hogs=4
domains=48,49
whole=0
log=''
while getopts 'r:k:d:wo:' opt; do
    case $opt in
        r) runs=$OPTARG ;;
        k) hogs=$OPTARG ;;
        d) domains=$OPTARG ;;
        w) whole=1 ;;
        o) log=$OPTARG ;;
        *) echo "usage: $0 [-r RUNS] [-k HOGS] [-d DOMAINS] [-w] [-o LOG]" >&2; exit 2 ;;
    esac
done
cd "$(dirname "$0")/.." || exit 2
py=.venv/bin/python
if [ ! -x "$py" ]; then
    echo "no $py: python3 -m venv .venv && .venv/bin/pip install -e '.[ros,test]'" >&2
    exit 2
fi
[ -n "$log" ] || log=$(mktemp -d /tmp/tests_under_load.XXXXXX)
mkdir -p "$log"

hog_pids=()
sampler=''
copy_pids=()
cleanup() {
    for p in "${copy_pids[@]}"; do kill -- "-$p" 2>/dev/null; done
    for p in "${hog_pids[@]}"; do kill "$p" 2>/dev/null; done
    [ -n "$sampler" ] && kill "$sampler" 2>/dev/null
    wait 2>/dev/null
}
trap cleanup EXIT
trap 'exit 130' INT TERM

if [ "$whole" = 1 ]; then
    targets=()
    what='the whole suite (.venv/bin/python -m pytest)'
else
    targets=(test/*/nodes/)
    what="the node tests (${targets[*]})"
fi
IFS=, read -r -a domain_list <<< "$domains"
echo "$(date -u '+%F %T UTC'): $what, $runs run(s), $hogs CPU hog(s), copies on ROS domains" \
     "${domain_list[*]}, $(nproc) CPUs; output in $log"

for ((i = 0; i < hogs; i++)); do
    python3 -c 'while True: pass' &
    hog_pids+=($!)
done

failed=0
for ((run = 1; run <= runs; run++)); do
    samples="$log/load_run$run.txt"
    : > "$samples"
    ( while true; do cut -d' ' -f1 /proc/loadavg >> "$samples"; sleep 5; done ) &
    sampler=$!
    start=$(date +%s)
    copy_pids=()
    for d in "${domain_list[@]}"; do
        out="$log/run${run}_domain$d.txt"
        # a session of its own per copy (the cleanup ends its group)
        setsid env BIPED_BALANCE_TEST_DOMAIN_ID="$d" \
            bash -c 's=$(date +%s%N); "$0" -m pytest -q -p no:cacheprovider "${@:2}" > "$1" 2>&1;
                     rc=$?; echo "wall_s $(( ($(date +%s%N) - s) / 1000000000 ))" >> "$1"; exit $rc' \
            "$py" "$out" "${targets[@]}" &
        copy_pids+=($!)
    done
    k=0
    for p in "${copy_pids[@]}"; do
        d=${domain_list[$k]}
        k=$((k + 1))
        wait "$p"
        rc=$?
        [ "$rc" = 0 ] || failed=1
        out="$log/run${run}_domain$d.txt"
        summary=$(grep -E '^(=+ )?[0-9]+ (passed|failed|error)' "$out" | tail -1 | tr -d '=')
        wall=$(awk '/^wall_s/ {print $2}' "$out")
        echo "run $run domain $d: exit $rc, ${summary:-no summary} ($wall s wall)"
    done
    copy_pids=()
    kill "$sampler" 2>/dev/null
    wait "$sampler" 2>/dev/null
    sampler=''
    cut -d' ' -f1 /proc/loadavg >> "$samples"
    awk -v run="$run" -v t="$(( $(date +%s) - start ))" \
        '{s += $1; if ($1 > m) m = $1; n++}
         END {printf "run %d: %d s, load average (1 min) mean %.2f max %.2f over %d samples\n",
              run, t, s / n, m, n}' "$samples"
    alive=0
    for p in "${hog_pids[@]}"; do kill -0 "$p" 2>/dev/null && alive=$((alive + 1)); done
    [ "$alive" = "$hogs" ] || { echo "only $alive of $hogs hogs still ran" >&2; failed=1; }
done
echo "$(date -u '+%F %T UTC'): done, $([ "$failed" = 0 ] && echo 'all passed' || echo 'FAILURES')"
exit "$failed"
