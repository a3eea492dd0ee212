"""Fig. 4 from sweep folders of small scenes: the table, the figure and the three laws of <rho>(R).

Usage::

    python scripts/fig4_fast.py runs/fig4s/N500_Lx20 runs/fig4s/N500_Lx20_wide runs/fig4s/N1000_Lx28 \
        [--use 2.0=N1000_Lx28 --use 2.5=N1000_Lx28] [-o docs/figures/fig4_fast]

Every folder is a ``granclog sweep`` folder (one run file per hole R and seed,
each seed its own deposit and burn-in).  Per folder and hole it prints, over
the seeds (each pile keeps a level of its own for its whole run, so the seeds
are the independent samples): ``<rho>`` and ``P(1)`` with their 95% t
intervals between seeds (and the half-width of ``<rho>`` relative to it), the
median ``tau_int`` of the runs' ``rho`` series, the mean grains per arch
(runs made with ``measure.arches = true``) with its interval between seeds,
and the wall time per seed (``elapsed_s``; a loaded machine inflates it).

The figure and the law fits take one point per hole: by default from the
first folder listed that has the hole, or the folder named by ``--use
R=FOLDER`` (the folder's last path component).  The fits are weighted by the
between-seed intervals (1 sigma = half-width / t), through
:func:`granclog.analysis.fit_mean_law` (the paper's exp(alpha (R/r - 1)), the
area law exp(C (R/r)^2) and the divergence A (xc - R/r)^(-gamma)).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy import stats

from granclog import analysis as an
from granclog.analysis.summary import arch_records
from granclog.runner.tradeoff import numbers
from scenes import scene_name, scene_runs   # scripts/scenes.py, beside this script


def seed_interval(values, ci=0.95):
    """Mean of per-seed values with the half-width of its t interval between seeds
    (:func:`granclog.runner.tradeoff.numbers.seed_interval`): (mean, half-width)."""
    m, lo, hi = numbers.seed_interval(values, ci)
    return m, (hi - lo) / 2


def welch_summary(m1, h1, k1, m2, h2, k2, ci=0.95):
    """The difference m1 - m2 of two means given as (mean, 95% t half-width, seeds), with the
    half-width of its Welch interval (unpaired: independent seeds, different scenes)."""
    t = lambda k: stats.t.ppf(0.5 + ci / 2, k - 1)  # noqa: E731
    v1, v2 = (h1 / t(k1)) ** 2, (h2 / t(k2)) ** 2
    dof = (v1 + v2) ** 2 / (v1 ** 2 / (k1 - 1) + v2 ** 2 / (k2 - 1))
    return m1 - m2, float(stats.t.ppf(0.5 + ci / 2, dof) * np.sqrt(v1 + v2))


def hole_stats(runs):
    rho = [np.asarray(r.observables["rho"]) for r in runs]
    c = runs[0].config
    sizes = []
    for r in runs:
        rec = arch_records(r)
        size = None if rec is None else np.asarray(rec[0], float)
        sizes.append(np.nan if size is None or not (size > 0).any() else size[size > 0].mean())
    return dict(
        scene=scene_name(runs[0]), r=float(c["grains"]["radius"]),
        delta=float(c["dynamics"]["delta"]), seeds=len(runs), aval=int(np.median([x.size for x in rho])),
        rho=seed_interval([x.mean() for x in rho]), p1=seed_interval([np.mean(x == 1) for x in rho]),
        tau=float(np.median([an.integrated_autocorr_time([x]) for x in rho])),
        arch=seed_interval(sizes), wall=float(np.mean([float(r.counters["elapsed_s"]) for r in runs])),
        wall_total=float(np.sum([float(r.counters["elapsed_s"]) for r in runs])), pooled=np.concatenate(rho),
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+")
    ap.add_argument("--use", action="append", default=[], metavar="R=FOLDER",
                    help="take hole R of the figure and the fits from FOLDER (its last path component)")
    ap.add_argument("--ref", action="append", default=[], metavar="R:delta:rho,h,K[:p1,h,K]",
                    help="a reference point (another scene's published numbers): mean, 95%% half-width and seeds "
                         "of <rho> (and of P(1)) at hole R and step delta; prints the Welch deviation of every "
                         "folder's point at the same R and delta")
    ap.add_argument("-o", "--out", default=None, help="figure stem (writes STEM.png and STEM_laws.png)")
    a = ap.parse_args(argv)
    use = {float(k): v for k, v in (u.split("=", 1) for u in a.use)}
    table = []  # (folder name, R, stats)
    for f in a.folders:
        for R, runs in sorted(scene_runs(f).items()):
            table.append((Path(f).name, R, hole_stats(runs)))
    print("| folder | scene | delta | R (R/r) | seeds x aval | `<rho>` | ± % | tau_int | `P(1)` | grains/arch "
          "| wall s/seed |")
    print("|" + "---|" * 11)
    for name, R, s in table:
        m, h = s["rho"]
        p, ph = s["p1"]
        am, ah = s["arch"]
        print(f"| {name} | {s['scene']} | {s['delta']:g} | {R:g} ({R / s['r']:.2f}) | {s['seeds']} x {s['aval']} "
              f"| {m:.3f} ± {h:.3f} | {100 * h / m:.1f} | {s['tau']:.1f} | {p:.3f} ± {ph:.3f} "
              f"| {am:.2f} ± {ah:.2f} | {s['wall']:.0f} |")
    print(f"\nwall time of all these runs: {sum(s['wall_total'] for _, _, s in table) / 3600:.2f} h")
    if a.ref:
        print("\n| folder | delta | R | Δ`<rho>` (Welch) | Δ`P(1)` (Welch) |\n|---|---|---|---|---|")
    for ref in a.ref:
        R, delta, *obs = ref.split(":")
        R, delta = float(R), float(delta)
        refs = [tuple(map(float, o.split(","))) for o in obs]
        for name, R2, s in table:
            if R2 != R or s["delta"] != delta:
                continue
            cells = []
            for (m, h, k), key, rel in zip(refs, ("rho", "p1"), (True, False)):
                d, hw = welch_summary(s[key][0], s[key][1], s["seeds"], m, h, int(k))
                cells.append(f"{100 * d / m:+.1f} ± {100 * hw / m:.1f}%" if rel else f"{d:+.3f} ± {hw:.3f}")
            cells += ["-"] * (2 - len(cells))
            print(f"| {name} | {delta:g} | {R:g} | {cells[0]} | {cells[1]} |")

    points = {}
    for name, R, s in table:
        if (R in use and use[R] == name) or (R not in use and R not in points):
            points[R] = (name, s)
    Rs = sorted(points)
    x = np.array([R / points[R][1]["r"] for R in Rs])
    y = np.array([points[R][1]["rho"][0] for R in Rs])
    err = np.array([points[R][1]["rho"][1] / stats.t.ppf(0.975, points[R][1]["seeds"] - 1) for R in Rs])
    print("\nfigure and fits from: " + ", ".join(f"R={R:g}: {points[R][0]}" for R in Rs))
    fits = {}
    for law in an.MEAN_LAWS:
        try:
            fit = an.fit_mean_law(x, y, err, law)
        except (ValueError, RuntimeError) as exc:
            print(f"  {law}: no fit ({exc})")
            continue
        fits[law] = fit
        pars = ", ".join(f"{k} = {v:.3g} ± {fit.errors[k]:.2g}" for k, v in fit.params.items())
        print(f"  {law}: {fit.formula}: {pars}; chi2/dof = {fit.chi2:.1f}/{fit.dof}")
    if a.out:
        figures(points, fits, Path(a.out))


def figures(points, fits, out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    for R in sorted(points):
        name, s = points[R]
        xs, d, n = an.log_binned_density(s["pooled"])
        ax.loglog(xs[n > 0], d[n > 0], "o-", ms=3, lw=1, label=f"R = {R:g} ({s['scene']}, {s['seeds']} seeds)")
    ax.set(xlabel=r"$\rho$", ylabel=r"$P(\rho)$", title=r"Fig. 4, $\delta$ = " + f"{s['delta']:g}")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out.with_suffix(".png"), dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    Rs = sorted(points)
    x = np.array([R / points[R][1]["r"] for R in Rs])
    y = np.array([points[R][1]["rho"][0] for R in Rs])
    h = np.array([points[R][1]["rho"][1] for R in Rs])
    ax.errorbar(x, y, yerr=h, fmt="ko", ms=4, capsize=3, label=r"$\langle\rho\rangle$, 95% between seeds")
    xx = np.linspace(x.min() * 0.95, x.max() * 1.08, 200)
    for law, fit in fits.items():
        ax.plot(xx, fit(xx), lw=1, label=f"{law}: {fit.formula} ($\\chi^2$/dof {fit.chi2:.1f}/{fit.dof})")
    ax.set(yscale="log", xlabel="R / r", ylabel=r"$\langle\rho\rangle$")
    ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(out.with_name(out.name + "_laws.png"), dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
