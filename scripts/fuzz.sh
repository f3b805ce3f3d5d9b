#!/usr/bin/env bash
# Runs every fuzz target (fuzz/, cargo-fuzz + libFuzzer) for a bounded time, then keeps the corpus
# small: new inputs worth keeping land in fuzz/corpus/<target>/ (commit them; the test suite replays
# them through the same checks). A crash stops the script and leaves its input in fuzz/artifacts/.
#   bash scripts/fuzz.sh [SECONDS_PER_TARGET] [TARGET...]     (default 60 s, every target)
# Needs cargo-fuzz (`cargo install cargo-fuzz --locked`); on a stable toolchain the script sets
# RUSTC_BOOTSTRAP=1, which libFuzzer's sanitizer flags need.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../fuzz"
seconds="${1:-60}"
shift || true
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  mapfile -t targets < <(cargo fuzz list)
fi
export RUSTC_BOOTSTRAP=1
for t in "${targets[@]}"; do
  echo "fuzz: $t for ${seconds} s"
  cargo fuzz run "$t" "corpus/$t" -- -max_total_time="$seconds" -print_final_stats=1 2>&1 \
    | grep -E "^(#[0-9]+.*DONE|stat::number_of_executed_units|stat::peak_rss_mb|==[0-9]+==|SUMMARY|Done)" || true
  # libFuzzer exits non-zero on a crash; pipefail would hide it behind grep, so check for artifacts.
  if compgen -G "artifacts/$t/*" > /dev/null; then
    echo "fuzz: $t found a failing input:"; ls "artifacts/$t"; exit 1
  fi
  cargo fuzz cmin "$t" "corpus/$t" > /dev/null 2>&1
  echo "fuzz: $t corpus now $(ls "corpus/$t" | wc -l) inputs"
done
