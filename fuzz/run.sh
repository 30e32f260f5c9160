#!/usr/bin/env bash
# Runs every fuzz target (libFuzzer through cargo-fuzz, nightly toolchain) for FUZZ_SECONDS each
# (default 600), FUZZ_JOBS at a time (default 1), seeded from ../shared/data by seeds.py.
# Prints executions per target; copies every crash, timeout or out-of-memory input into
# tests/data/fuzz/TARGET/, where `cargo test` replays them.
#
#   fuzz/run.sh [TARGET...]        (cargo install cargo-fuzz; rustup toolchain install nightly)
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${FUZZ_SECONDS:-600}
jobs=${FUZZ_JOBS:-1}
data=${VOLSTUDIO_DATA:-../shared/data}
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  targets=(nrrd metaimage nifti dicom vtk vti slc vtkjs voreen image preset)
fi
mkdir -p fuzz/corpus fuzz/logs
if command -v dcmconv >/dev/null && [ ! -d fuzz/corpus/.fixtures ]; then
  tests/data/dicom_fixtures.sh "$data/slicer_cthead_dicom/CTHead40.dcm" fuzz/corpus/.fixtures
fi
python3 fuzz/seeds.py "$data" fuzz/corpus fuzz/corpus/.fixtures
cargo +nightly fuzz build -O
run_one() {
  t=$1
  mkdir -p "fuzz/artifacts/$t"
  # -rss_limit_mb also bounds single allocations (malloc_limit_mb defaults to it).
  cargo +nightly fuzz run -O "$t" "fuzz/corpus/$t" -- \
    -max_total_time="$secs" -rss_limit_mb=2048 -timeout=10 -print_final_stats=1 \
    -artifact_prefix="fuzz/artifacts/$t/" >"fuzz/logs/$t.log" 2>&1 || true
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "fuzz/logs/$t.log" | grep -o '[0-9]*$' || echo "?")
  found=$(ls "fuzz/artifacts/$t" 2>/dev/null | wc -l)
  echo "$t executions=$execs findings=$found"
}
export -f run_one
export secs
printf '%s\n' "${targets[@]}" | xargs -P "$jobs" -I{} bash -c 'run_one {}' | tee fuzz/logs/summary.txt
for t in "${targets[@]}"; do
  for f in fuzz/artifacts/"$t"/*; do
    [ -e "$f" ] || continue
    mkdir -p "tests/data/fuzz/$t"
    cp "$f" "tests/data/fuzz/$t/"
  done
done
