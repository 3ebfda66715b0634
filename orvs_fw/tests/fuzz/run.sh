#!/usr/bin/env bash
# Run every libFuzzer executable named fuzz_* under BUILD_DIR, each with its seed
# corpus orvs_fw/tests/fuzz/corpus/<target>/ (created if missing; read only) and a
# working corpus under BUILD_DIR/fuzz-work/<target>/ (where new inputs go, so the
# tree stays clean), sharing SECONDS_TOTAL between them (at least 1 s each).
# With --per-target (or FUZZ_PER_TARGET=1) SECONDS is per target instead.
# Prints the executions each reached; exits nonzero on any crash, leak or timeout
# (the reproducer is left in BUILD_DIR/fuzz-work/<target>/artifacts/).
#
# usage: run.sh BUILD_DIR SECONDS [--per-target]
set -euo pipefail

if [[ $# -lt 2 ]]; then
  echo "usage: $0 BUILD_DIR SECONDS [--per-target]" >&2
  exit 2
fi
build=$1
seconds=$2
per_target=${FUZZ_PER_TARGET:-0}
[[ ${3:-} == --per-target ]] && per_target=1
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)

if [[ ! -d $build ]]; then
  echo "run.sh: $build: no such build directory (make fuzz-build first)" >&2
  exit 2
fi
mapfile -t targets < <(find "$build" -type f -name 'fuzz_*' -perm -u+x \
  -not -path '*/CMakeFiles/*' -not -path '*/fuzz-work/*' | sort)
if [[ ${#targets[@]} -eq 0 ]]; then
  echo "run.sh: no fuzz_* executables under $build" >&2
  exit 2
fi

if [[ $per_target == 1 ]]; then
  each=$seconds
else
  each=$(( seconds / ${#targets[@]} ))
fi
(( each < 1 )) && each=1

status=0
for exe in "${targets[@]}"; do
  name=$(basename "$exe")
  seeds="$here/corpus/$name"
  work="$build/fuzz-work/$name"
  mkdir -p "$seeds" "$work/corpus" "$work/artifacts"
  log="$work/last.log"
  if "$exe" -max_total_time="$each" -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 \
      -artifact_prefix="$work/artifacts/" "$work/corpus" "$seeds" >"$log" 2>&1; then
    result=ok
  else
    result=FAILED
    status=1
  fi
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  cov=$(grep -o 'cov: [0-9]*' "$log" | tail -1 | cut -d' ' -f2)
  printf '%-20s %-6s %10s execs in %3d s (coverage %s)\n' "$name" "$result" "${execs:-?}" "$each" "${cov:-?}"
  if [[ $result != ok ]]; then
    grep -E 'ERROR|SUMMARY|Test unit written' "$log" | head -5 >&2 || true
  fi
done
exit $status
