#!/usr/bin/env bash
# Runs every fuzz target (fuzz/targets, cargo-fuzz + libFuzzer) for a bounded time, then keeps the
# corpus small: new inputs worth keeping land in fuzz/corpus/<target>/ (commit them; the test suite
# replays them through the same checks). A crash stops the script and leaves its input in
# fuzz/targets/artifacts/.
#   bash scripts/fuzz.sh [SECONDS_PER_TARGET] [TARGET...]     (default 60 s, every target)
# Needs cargo-fuzz (`cargo install cargo-fuzz --locked`); on a stable toolchain the script sets
# RUSTC_BOOTSTRAP=1, which libFuzzer's sanitizer flags need.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../fuzz/targets"
seconds="${1:-60}"
shift || true
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  mapfile -t targets < <(cargo fuzz list --fuzz-dir .)
fi
export RUSTC_BOOTSTRAP=1
for t in "${targets[@]}"; do
  echo "fuzz: $t for ${seconds} s"
  log="target/fuzz-$t.log"
  mkdir -p target
  if ! cargo fuzz run --fuzz-dir . "$t" "../corpus/$t" -- -max_total_time="$seconds" \
      -print_final_stats=1 > "$log" 2>&1; then
    tail -n 40 "$log"
    echo "fuzz: $t failed (log: fuzz/targets/$log; a failing input is in fuzz/targets/artifacts/$t/)"
    exit 1
  fi
  grep -E "^(stat::number_of_executed_units|stat::average_exec_per_sec|stat::new_units_added|stat::peak_rss_mb)|^#[0-9]+ +DONE" "$log" || true
  # Minimize, keeping the named regressions (inputs of fixed findings) whatever their coverage.
  keep="$(mktemp -d)"
  cp ../corpus/"$t"/regression-* "$keep"/ 2>/dev/null || true
  cargo fuzz cmin --fuzz-dir . "$t" "../corpus/$t" > /dev/null 2>&1
  cp "$keep"/regression-* ../corpus/"$t"/ 2>/dev/null || true
  rm -rf "$keep"
  echo "fuzz: $t corpus now $(ls "../corpus/$t" | wc -l) inputs"
done
