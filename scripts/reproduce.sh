#!/usr/bin/env bash
# Regenerate the paper's figures (Figs. 1-4 and the two law plots), the wider-hole extension and the
# arch statistics with granclog.
#
#   scripts/reproduce.sh                 # quick scale: minutes per figure
#   SCALE=full scripts/reproduce.sh      # the paper's scale (configs/fig*.toml): days on one core,
#                                        # use WORKERS=... or a Dask scheduler (SCHEDULER=tcp://...)
#
# Runs go to $OUT (default runs/reproduce-$SCALE), figures to $FIG/<figure> (default $OUT/figures).
# Every step resumes: run the script again after an interruption.
set -euo pipefail
SCALE=${SCALE:-quick}
case "$SCALE" in quick) sfx=_quick ;; full) sfx= ;; *) echo "SCALE must be quick or full" >&2; exit 2 ;; esac
here=$(cd "$(dirname "$0")/.." && pwd)
OUT=${OUT:-runs/reproduce-$SCALE}
FIG=${FIG:-$OUT/figures}
SEEDS=${SEEDS:-1}
WORKERS=${WORKERS:-$(nproc)}
sched=()
[ -n "${SCHEDULER:-}" ] && sched=(--scheduler "$SCHEDULER")
mkdir -p "$OUT/fig3"

granclog run "$here/configs/fig1$sfx.toml" -o "$OUT/fig1.h5"                   # Fig. 1: snapshot, cones
granclog run "$here/configs/fig2$sfx.toml" -o "$OUT/fig2.h5"                   # Fig. 2: P(phi)
for N in 300 625 2500 10000; do                                                # Fig. 3: P(ds), R just below r
  granclog run "$here/configs/fig3_N$N$sfx.toml" -o "$OUT/fig3/N=$N.h5"
done
granclog sweep "$here/configs/fig4$sfx.toml" -o "$OUT/fig4" --seeds "$SEEDS" \
  --workers "$WORKERS" "${sched[@]}"                                            # Fig. 4 and the laws
granclog sweep "$here/configs/fig4_wide$sfx.toml" -o "$OUT/fig4x" --seeds "$SEEDS" \
  --workers "$WORKERS" "${sched[@]}"                                            # beyond: wider holes
granclog sweep "$here/configs/arches$sfx.toml" -o "$OUT/arches" \
  --workers "$WORKERS" "${sched[@]}"                                            # beyond: arch statistics
# one folder per figure, each with the summary.json of its fitted numbers
granclog plot "$OUT/fig1.h5" --only fig1 -o "$FIG/fig1"
granclog plot "$OUT/fig2.h5" --only fig2 -o "$FIG/fig2"
granclog plot "$OUT/fig3" --only fig3 -o "$FIG/fig3"
granclog plot "$OUT/fig4" --only fig4 --only laws -o "$FIG/fig4"
granclog plot "$OUT/fig4" "$OUT/fig4x" --only fig4 --only laws -o "$FIG/fig4_wide"
granclog plot "$OUT/arches" --only arches -o "$FIG/arches"
echo "figures in $FIG/{fig1,fig2,fig3,fig4,fig4_wide,arches} (each summary.json holds the fitted numbers)"
