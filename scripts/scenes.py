"""The outflow against scene size: sweep folders of one protocol at several (N, Lx).

Usage::

    python scripts/scenes.py runs/scenes/N500_Lx20 runs/scenes/N1000_Lx28 ... \
        --ref runs/scenes/N4000_Lx50 -o docs/figures/scenes

Every folder is a ``granclog sweep`` folder (one run file per hole R and seed).
Per folder and hole it prints, over the seeds (each pile keeps a level of its
own, so the seeds are the independent samples):

- ``<rho>`` and ``P(1)`` with their 95% t intervals between seeds, beside the
  median ``tau_int`` of the runs;
- the unpaired (Welch) deviation from the reference folder's scene at the same
  hole: relative for ``<rho>``, absolute for ``P(1)`` (different scenes have
  different deposits, so there is no pairing by seed);
- the power-law tail exponent of the pooled outflows (maximum likelihood,
  ``granclog.analysis.fit_tail``, with its standard error, which treats the
  pooled avalanches as independent, its ``xmin`` and the normalised
  log-likelihood ratio R against the exponential: R > 0 favours the power law);
- the cost per seed: the engine's grain moves over the deposit, burn-in and
  measurement (the engine's ``moves`` counter; a move costs about the same in
  every scene, and the count does not depend on the machine's load), its ratio
  to the reference scene's, and the wall time per seed (``elapsed_s``, which
  a loaded machine inflates).

It draws ``<rho> P(rho)`` against ``rho / <rho>`` per hole (the shape of the
distribution, scene by scene) and the relaxation from the deposit: the
records of the whole run (burn-in, then measurement) in bins of outflowing
grains per N, pooled over the seeds (:func:`relaxation`).
"""
from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

import numpy as np
from scipy import stats

from granclog import analysis as an
from granclog.runner.tradeoff.numbers import seed_interval
from granclog.store import load_run


def welch(a, b, ci=0.95):
    """Mean difference a - b of independent samples with its Welch t interval."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    d = a.mean() - b.mean()
    se = np.sqrt(va + vb)
    dof = (va + vb) ** 2 / (va ** 2 / (a.size - 1) + vb ** 2 / (b.size - 1)) if se > 0 else np.inf
    h = stats.t.ppf(0.5 + ci / 2, dof) * se
    return d, d - h, d + h


def scene_runs(folder):
    """{R: [run, ...]} of a sweep folder's finished runs."""
    by_r = defaultdict(list)
    for f in sorted(Path(folder).rglob("*.h5")):
        run = load_run(f, arrays=False)
        if run.stage != "done":
            continue
        by_r[float(run.config["hole"]["R"])].append(run)
    return by_r


def scene_name(run):
    c = run.config
    return f"N={c['grains']['N']} Lx={c['bin']['Lx']:g}"


def per_seed(runs):
    rho = [np.asarray(r.observables["rho"]) for r in runs]
    return dict(
        rho=[x.mean() for x in rho], p1=[np.mean(x == 1) for x in rho],
        tau=float(np.median([an.integrated_autocorr_time([x]) for x in rho])),
        wall=[float(r.counters["elapsed_s"]) for r in runs], pooled=np.concatenate(rho),
        moves=[float(r.counters["engine_moves"]) for r in runs],
        aval=int(np.median([x.size for x in rho])),
    )


def fmt(m, lo, hi, nd=3):
    return f"{m:.{nd}f} ± {(hi - lo) / 2:.{nd}f}"


def table(scenes, ref_name):
    """The Markdown table; ``scenes`` is [(name, {R: per_seed stats})], the reference scene named ``ref_name``."""
    ref = dict(scenes)[ref_name]
    rows = ["| scene | R | seeds x aval | `<rho>` | tau_int | `P(1)` | tail alpha | Δ`<rho>` (Welch) | Δ`P(1)` (Welch) "
            "| moves/seed | cost vs ref | wall s/seed |", "|" + "---|" * 12]
    for name, by_r in scenes:
        for R in sorted(by_r):
            s, r = by_r[R], ref.get(R)
            tail = an.fit_tail(s["pooled"])
            alpha = (f"{tail.alpha:.2f} ± {tail.alpha_err:.2f} (xmin {tail.xmin:g}, R {tail.R:+.1f})"
                     if np.isfinite(tail.alpha) else "-")
            if name == ref_name:
                drho = dp1 = "(ref)"
                cost = "1"
            elif r is None:
                drho = dp1 = cost = "-"
            else:
                d = np.array(welch(s["rho"], r["rho"])) / np.mean(r["rho"]) * 100
                dp = welch(s["p1"], r["p1"])
                drho = f"{d[0]:+.1f} ± {(d[2] - d[1]) / 2:.1f}%"
                dp1 = f"{dp[0]:+.3f} ± {(dp[2] - dp[1]) / 2:.3f}"
                cost = f"{np.mean(s['moves']) / np.mean(r['moves']):.3f}"
            rows.append(f"| {name} | {R:g} | {len(s['rho'])} x {s['aval']} | {fmt(*seed_interval(s['rho']))} "
                        f"| {s['tau']:.1f} | {fmt(*seed_interval(s['p1']))} | {alpha} | {drho} | {dp1} "
                        f"| {np.mean(s['moves']):.3g} | {cost} | {np.mean(s['wall']):.0f} |")
    return "\n".join(rows)


def relaxation(runs, width=0.25):
    """The whole run (burn-in, then measurement) in bins of outflowing grains per N.

    Per bin: the pooled ratio over the seeds (the bin's outflow over its
    avalanches, and its share of rho = 1), with a delete-one-seed jackknife
    error.  A seed's own bin mean would be biased upwards where a bin holds
    few avalanches (one large avalanche fills it), so the measured stage is
    binned the same way instead of being compared with a plain mean.

    Returns the bin centres, (rho, error), (P(1), error) and the start of the
    measurement in outflow per N (the mean over the seeds).
    """
    N = runs[0].config["grains"]["N"]
    series = [np.concatenate([np.asarray(r.burnin["rho"])[1:], np.asarray(r.observables["rho"])]) for r in runs]
    top = min(np.cumsum(x)[-1] for x in series) / N
    edges = np.arange(0.0, top + width / 2, width)
    nb = edges.size - 1
    sums, counts, ones = (np.zeros((len(runs), nb)) for _ in range(3))
    for i, x in enumerate(series):
        k = np.digitize(np.cumsum(x) / N, edges) - 1
        ok = (k >= 0) & (k < nb)
        np.add.at(sums[i], k[ok], x[ok])
        np.add.at(counts[i], k[ok], 1)
        np.add.at(ones[i], k[ok], x[ok] == 1)

    def pooled(num):
        with np.errstate(invalid="ignore", divide="ignore"):
            m = num.sum(0) / counts.sum(0)
            loo = (num.sum(0) - num) / (counts.sum(0) - counts)
        n = len(runs)
        return m, np.sqrt((n - 1) / n * np.nansum((loo - loo.mean(0)) ** 2, axis=0))

    start = np.mean([np.sum(np.asarray(r.burnin["rho"])[1:]) / N for r in runs])
    return (edges[:-1] + edges[1:]) / 2, pooled(sums), pooled(ones), start


def relaxation_table(scenes, windows=((0.0, 0.25), (0.25, 0.5), (0.5, 1.0), (1.0, 2.0), (2.0, None))):
    """Per scene and hole: how far each window of the burn-in (in outflowing grains per N; None: to the end of the
    burn-in) lies from the same seed's measured stage, paired seed by seed, with the t interval over the seeds:
    relative for <rho>, absolute for P(1)."""
    rows = ["| scene | R | seeds | observable | " + " | ".join(
        f"{lo:g}-{'end' if hi is None else f'{hi:g}'} N" for lo, hi in windows) + " |", "|" + "---|" * (4 + len(windows))]
    for name, by_r in scenes:
        for R in sorted(by_r):
            runs = by_r[R]
            N = runs[0].config["grains"]["N"]
            for label, f, rel in (("<rho>", lambda x: x.mean(), True), ("P(1)", lambda x: np.mean(x == 1), False)):
                cells = []
                for lo, hi in windows:
                    d = []
                    for r in runs:
                        x = np.asarray(r.burnin["rho"])[1:]
                        t = np.cumsum(x) / N
                        sel = (t > lo) & (t <= (np.inf if hi is None else hi))
                        meas = np.asarray(r.observables["rho"])
                        if sel.sum() >= 5:  # a window of fewer avalanches (the end of a 2N burn-in) says nothing
                            d.append((f(x[sel]) - f(meas)) / (f(meas) if rel else 1.0))
                    m, lo_, hi_ = seed_interval(d)
                    if not np.isfinite(hi_ - lo_):
                        cells.append("-")
                    else:
                        cells.append(f"{m * 100:+.1f} ± {(hi_ - lo_) * 50:.1f}%" if rel else f"{m:+.3f} ± {(hi_ - lo_) / 2:.3f}")
                rows.append(f"| {name} | {R:g} | {len(runs)} | {label} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def figures(scenes, out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    holes = sorted({R for _, by_r in scenes for R in by_r})
    fig, axes = plt.subplots(1, len(holes), figsize=(4.5 * len(holes), 3.6), squeeze=False)
    for ax, R in zip(axes[0], holes):
        for name, by_r in scenes:
            if R not in by_r:
                continue
            rho = per_seed(by_r[R])["pooled"]
            m = rho.mean()
            x, d, n = an.log_binned_density(rho)
            ax.loglog(x[n > 0] / m, m * d[n > 0], "o-", ms=3, label=name)
        ax.set(title=f"R = {R:g}", xlabel=r"$\rho / \langle\rho\rangle$", ylabel=r"$\langle\rho\rangle P(\rho)$")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out.with_name(out.name + "_shape.png"), dpi=120)
    plt.close(fig)

    fig, axes = plt.subplots(2, len(holes), figsize=(4.5 * len(holes), 6), squeeze=False)
    for j, R in enumerate(holes):
        for name, by_r in scenes:
            if R not in by_r or not len(by_r[R][0].burnin.get("rho", [])):
                continue
            t, rb, pb, start = relaxation(by_r[R])
            for ax, (m, se) in zip(axes[:, j], (rb, pb)):
                line, = ax.plot(t, m, "-", lw=1, label=name)
                ax.fill_between(t, m - se, m + se, color=line.get_color(), alpha=0.2, lw=0)
                ax.axvline(start, color=line.get_color(), ls=":", lw=1)
        axes[0, j].set(title=f"R = {R:g} (dotted: the measurement starts)", ylabel=r"$\langle\rho\rangle$ in bin")
        axes[1, j].set(xlabel="outflowing grains / N", ylabel="P(1) in bin")
        axes[0, j].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out.with_name(out.name + "_burnin.png"), dpi=120)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+")
    ap.add_argument("--ref", required=True, help="the reference scene's sweep folder")
    ap.add_argument("-o", "--out", default=None, help="figure stem (writes STEM_shape.png and STEM_burnin.png)")
    a = ap.parse_args(argv)
    runs, stats_, ref_name = [], [], None
    for f in dict.fromkeys(a.folders + [a.ref]):
        by_r = scene_runs(f)
        if not by_r:
            continue
        name = f"{scene_name(next(iter(by_r.values()))[0])} ({Path(f).name})"
        ref_name = name if f == a.ref else ref_name
        runs.append((name, by_r))
        stats_.append((name, {R: per_seed(v) for R, v in by_r.items()}))
    print(table(stats_, ref_name))
    print()
    print(relaxation_table(runs))
    if a.out:
        figures(runs, Path(a.out))


if __name__ == "__main__":
    main()
