#!/usr/bin/env bash
# Runs every fuzz target (or the ones named) for SECONDS each with libFuzzer
# and prints one line per target: executions, corpus size, crashes found.
#
#   fuzz/run.sh 600            # every target, 10 minutes each
#   fuzz/run.sh 60 ply obj     # two targets, one minute each
#
# Needs cargo-fuzz (`cargo install cargo-fuzz`). The machine's toolchain is
# stable: RUSTC_BOOTSTRAP=1 lets cargo-fuzz pass its -Z sanitizer flags.
# Seeds are committed in fuzz/seeds/<target>; the growing corpus lives in the
# ignored fuzz/corpus/<target>, crashes in fuzz/artifacts/<target>. Every crash
# found becomes a regression test in tests/fuzz_regressions.rs.
# -malloc_limit_mb turns any single allocation above 256 MiB into a finding:
# a hostile header must be refused before it allocates.
set -euo pipefail
cd "$(dirname "$0")"
seconds="${1:?usage: fuzz/run.sh SECONDS [TARGET...]}"
shift
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
    targets=(ply obj depth_png rig manifest target model_file landmarks)
fi
export RUSTC_BOOTSTRAP=1
printf '%-10s %12s %8s %8s\n' target execs corpus crashes
for t in "${targets[@]}"; do
    mkdir -p "corpus/$t" "artifacts/$t"
    log="artifacts/$t/last-run.log"
    cargo fuzz run "$t" "corpus/$t" "seeds/$t" -- \
        -max_total_time="$seconds" -print_final_stats=1 \
        -rss_limit_mb=2048 -malloc_limit_mb=256 -timeout=10 \
        -artifact_prefix="artifacts/$t/" >"$log" 2>&1 || true
    execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo 0)
    corpus=$(find "corpus/$t" -type f | wc -l)
    crashes=$(find "artifacts/$t" -type f \( -name 'crash-*' -o -name 'oom-*' -o -name 'timeout-*' -o -name 'leak-*' \) | wc -l)
    printf '%-10s %12s %8s %8s\n' "$t" "$execs" "$corpus" "$crashes"
done
