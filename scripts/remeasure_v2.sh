#!/usr/bin/env bash
# The re-measurement of Fig. 4 and the wide holes with model version 2 (no grain
# hangs): 4 independent seeds x 5000 measured avalanches per R, each after its own
# deposit and the full 2N-outflow burn-in, the invariants checked after every
# avalanche (all pairs every 1000). Resumable: run the same command again.
#   scripts/remeasure_v2.sh [RUNS_DIR] [WORKERS] [AVALANCHES]
# It was run first with AVALANCHES = 1000 (a first look at every R and seed),
# then with the default 5000, which extends the finished runs.
set -euo pipefail
cd "$(dirname "$0")/.."
RUNS="${1:-runs/v2}"
W="${2:-2}"
A="${3:-5000}"
granclog sweep configs/fig4.toml -o "$RUNS/fig4" --seeds 4 --workers "$W" --quiet \
  --set 'hole.R=[0.75, 1.0, 1.25, 1.5, 2.0, 2.25, 2.5]' \
  --set protocol.avalanches="$A" --set measure.snapshot_every=500 \
  --set dynamics.check=true --set dynamics.check_every=1000
