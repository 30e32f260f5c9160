#!/usr/bin/env bash
# Distributed frames for N = 1, 2, 4 ranks side by side (docs/distributed.md, "Measured"):
# frames a second, the slowest rank's render time, compositing and gathering, the bytes each rank
# sends against binary swap's A(1 − 1/N). Needs an MPI build:
#   cargo build --release --features mpi
# Usage: benches/distributed.sh [VOLUME] [PRESET] [SIZE] [FRAMES] [ROUNDS]
# On a machine of C cores a rank gets C/N rendering threads (at least 1): the ranks share the
# machine's cores, so N beyond C oversubscribes them. `--bind-to none`: Open MPI binds each rank to one
# core when N ≤ 2, which would leave a lone rank one core for its threads.
set -euo pipefail
cd "$(dirname "$0")/.."
vol=${1:-synth:ct-anatomy:256}
preset=${2:-presets/optics-emission-absorption.json}
size=${3:-384x384}
frames=${4:-4}
rounds=${5:-2}
bin=target/release/volstudio
cores=$(nproc)
echo "# $(date -u +%F) on $(nproc) cores ($(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)); $vol, $preset, $size, medians of $frames frames, $rounds interleaved rounds"
echo "| round | N | threads/rank | frames/s | frame s | render s (slowest) | render s per rank | composite s | gather s | bytes sent per rank | A(1 − 1/N) |"
echo "|---|---|---|---|---|---|---|---|---|---|---|"
for r in $(seq 1 "$rounds"); do
  for n in 1 2 4; do
    t=$(( cores / n )); [ "$t" -lt 1 ] && t=1
    RAYON_NUM_THREADS=$t mpirun --allow-run-as-root --oversubscribe --bind-to none -np "$n" "$bin" bench "$vol" --preset "$preset" \
      --size "$size" --frames "$frames" --distributed --json 2>/dev/null |
      python3 -c "
import json, sys
v = json.load(sys.stdin)
f = lambda x: f'{x:.3f}'
print('| $r | $n | $t | %.2f | %s | %s | %s | %.4f | %.4f | %s | %.0f |' % (v['fps'], f(v['frame_s']), f(v['render_s']),
      ', '.join(f(x) for x in v['render_s_per_rank']), v['composite_s'], v['gather_s'],
      ', '.join('%.0f' % b for b in v['round_bytes_per_rank']), v['binary_swap_bytes']))"
  done
done
