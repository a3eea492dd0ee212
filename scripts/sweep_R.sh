#!/usr/bin/env bash
# A sweep over the hole size R as a plain shell loop: one `granclog run` per R.
#
#   scripts/sweep_R.sh [CONFIG [OUTDIR [R ...]]]
#   scripts/sweep_R.sh configs/fig4_quick.toml runs/fig4 0.75 1.0 1.25 1.5 2.0
#
# Each run goes to OUTDIR/R=<R>/seed=0.h5, the file `granclog sweep` writes for seed
# index 0 (the config's own seed), so this loop and `granclog sweep` can share (and
# resume) one folder; write R as Python prints floats (1.0, not 1) for the names to
# agree. Rerunning the script resumes unfinished runs and skips finished ones. At the
# end `granclog plot OUTDIR` draws the figures of the folder into $FIGDIR (default
# OUTDIR/figs; FIGDIR= skips plotting). Exit status 1 if any run failed.
set -u

config=${1:-configs/fig4_quick.toml}
outdir=${2:-runs/fig4}
shift $(($# < 2 ? $# : 2))
if [ $# -gt 0 ]; then Rs=("$@"); else Rs=(0.75 1.0 1.25 1.5 2.0); fi
figdir=${FIGDIR-$outdir/figs}

status=0
for R in "${Rs[@]}"; do
  if ! granclog run "$config" --set "hole.R=$R" -o "$outdir/R=$R/seed=0.h5" --quiet; then
    echo "sweep_R.sh: the run with R=$R failed" >&2
    status=1
  fi
done

if [ -n "$figdir" ]; then
  granclog plot "$outdir" -o "$figdir" >/dev/null || status=1
fi
exit $status
