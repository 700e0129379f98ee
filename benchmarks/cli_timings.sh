#!/bin/sh
# The timings that README.md and `sosvv reproduce --help` quote (issue 17 item 5): the quick
# F-16 subset and the README's main command, each once, with /usr/bin/time -v (wall, user and
# system CPU, peak RSS) and the machine's load before and after.
# Usage: sh benchmarks/cli_timings.sh [OUTDIR]   (results: OUTDIR/*.time; default /tmp/sosvv-timings)
set -u
out=${1:-/tmp/sosvv-timings}
mkdir -p "$out"
export OPENBLAS_NUM_THREADS=1
run() {
    name=$1; shift
    uptime > "$out/$name.time"
    /usr/bin/time -v "$@" > "$out/$name.out" 2>> "$out/$name.time"
    echo "exit $?" >> "$out/$name.time"
    uptime >> "$out/$name.time"
    grep -E "load average|Elapsed|User time|System time|Maximum resident|^exit" "$out/$name.time"
}
run reproduce-case1-lqr sosvv reproduce --case 1 --controller lqr --order 1..3
rm -rf "$out/certs"
run readme-main sosvv bound examples/cubic1d.toml --order 2..5 --certificate-dir "$out/certs" --verify
