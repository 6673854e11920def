#!/usr/bin/env bash
# Fuzzes every file reader for a bounded time (not part of the default test run):
#   ci/fuzz.sh [SECONDS per target, default 60] [TARGET...]
# Targets: npz safetensors motion_json amass smplx ply scene (fuzz/fuzz_targets). Each starts
# from the committed seeds (fuzz/corpus/<target>, written by fuzz/seeds.py) plus what earlier
# runs found (target/fuzz-corpus, outside git). A crash, a timeout or an allocation beyond the
# budget fails the script; the input is kept under fuzz/artifacts/<target>/ to reproduce with
#   cd fuzz && cargo +nightly fuzz run TARGET artifacts/TARGET/crash-...
# Needs a nightly toolchain (rustup toolchain install nightly) and cargo-fuzz (installed here
# when missing).
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-60}
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(npz safetensors motion_json amass smplx ply scene)
rustup run nightly rustc --version >/dev/null 2>&1 || { echo "ci/fuzz.sh: needs the nightly toolchain: rustup toolchain install nightly" >&2; exit 1; }
command -v cargo-fuzz >/dev/null || cargo install --locked cargo-fuzz
# The budget: no array beyond 64 MiB is accepted (the readers check declared sizes against
# it before allocating), and libFuzzer fails any single allocation over 256 MiB or a process
# over 2 GiB.
export PERSONA_MAX_ARRAY_BYTES=$((64 << 20))
status=0
for t in "${targets[@]}"; do
  found=target/fuzz-corpus/$t
  mkdir -p "$found"
  echo "== fuzz $t for ${seconds} s"
  if ! (cd fuzz && cargo +nightly fuzz run "$t" "../$found" "corpus/$t" -- \
      -max_total_time="$seconds" -rss_limit_mb=2048 -malloc_limit_mb=256 -timeout=10 -max_len=65536 -print_final_stats=1 2>&1 | tail -n 25); then
    echo "ci/fuzz.sh: $t FAILED (input in fuzz/artifacts/$t/)" >&2
    status=1
  fi
done
exit $status
