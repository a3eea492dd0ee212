"""Silos with walls: the outflow between periodic, rough and smooth walls, under an obstacle and in a hopper.

Usage::

    python scripts/silos.py [ROOT] [--flat FOLDER] [--obstacle-flat FOLDER] [-o PREFIX]

``ROOT`` (default ``runs/walls``) holds ``granclog sweep`` folders (one
run file ``R=<R>/seed=<k>.h5`` per outlet and seed, each seed its own deposit
and burn-in), made by::

    granclog sweep silo_rough -o runs/walls/rough --seeds 8
    granclog sweep silo_rough -o runs/walls/periodic --seeds 8 --set 'scene.walls="periodic"'
    granclog sweep silo_smooth -o runs/walls/smooth --seeds 8
    # the outlet D/d = 4, 300 measured avalanches a seed
    granclog sweep silo_rough -o runs/walls/periodic_R4 --seeds 8 --set 'scene.walls="periodic"' \
        --set hole.R=2.8284271247461903 --set protocol.avalanches=300
    granclog sweep silo_rough -o runs/walls/rough_R4 --seeds 8 --set 'scene.walls="rough"' \
        --set hole.R=2.8284271247461903 --set protocol.avalanches=300
    granclog sweep silo_rough -o runs/walls/smooth_R4 --seeds 8 --set 'scene.walls="smooth"' \
        --set hole.R=2.8284271247461903 --set protocol.avalanches=300
    # an obstacle (a ring of diameter 2R) whose lowest point is H above the floor, for
    # H in 1.4142135623730951 2.1213203435596424 2.8284271247461903 4.242640687119285 5.656854249492381 8.48528137423857
    granclog sweep silo_obstacle -o runs/walls/obstacle_h<H> --seeds 8 --set scene.obstacle.height=<H>
    # a hopper, for A in 30 45 60 75
    granclog sweep hopper -o runs/walls/hopper_<A> --seeds 8 --set scene.hopper.angle_deg=<A>.0

and the obstacle's baseline in its own bin (``silo_obstacle`` is Ly = 110, the silo Ly = 80: above a
high obstacle the pile can lean and fill one side)::

    granclog sweep silo_obstacle -o runs/walls/obstacle_none --seeds 8 --set scene.obstacle.diameter=0.0

All of them are N = 700 grains in Lx = 28, delta = 0.1; the wall
folders have the outlets D/d = R/r = 1.5, 2, 2.5, 3, 3.5 (600 measured
avalanches a seed) and 4 (the ``*_R4`` folders, 300); the obstacle and hopper
folders have D/d = 2.5 between rough walls.  The hopper's baseline is the
flat rough silo at the same outlet, ``rough/R=1.7677669529663689`` (``--flat``
names another folder); the obstacle's is ``obstacle_none/`` where it is
there (``--obstacle-flat`` names another), else the hopper's, and the other
flat silo is shown beside it.  A baseline of another Ly or R than the runs
it is compared with is said below the table.

Only finished runs are used (``stage`` done, :func:`scenes.scene_runs`); every
folder read is printed with its run files, the runs used and the runs skipped,
and a folder that is not there is printed as missing.  Printed, as Markdown
tables (each seed is a pile with a level of its own for its whole run, so the
seeds are the independent samples and every interval is a 95% t interval
between seeds, :func:`fig4_fast.seed_interval`):

a. per wall type and outlet: ``<rho>``, ``P(1)``, the relative half-width of
   ``<rho>``, the median ``tau_int`` of the runs' ``rho`` series, seeds x
   avalanches, the wall time per seed (``elapsed_s``; a loaded machine inflates
   it), and the unpaired (Welch) deviation of rough and smooth walls from the
   periodic bin at the same outlet (:func:`fig4_fast.welch_summary`): relative
   for ``<rho>``, absolute for ``P(1)``;
b. the tail of the pooled ``rho`` samples of all seeds (pooling is for the
   shape only): :func:`granclog.analysis.fit_tail`'s likelihood-ratio test of
   a power law against an exponential (geometric) tail above its ``xmin``
   (R > 0 favours the power law; the p value treats the pooled avalanches as
   independent), with the exponential's decay length ``1/lam`` (in grains and
   in units of ``<rho>``) and the power law's exponent;
c. the three laws of ``<rho>(D/d)`` per wall type
   (:func:`granclog.analysis.fit_mean_law`, weighted by the between-seed
   intervals, 1 sigma = half-width / t, as ``scripts/fig4_fast.py``), and the
   law of lowest chi^2/dof;
d. the obstacle: ``<rho>`` and ``P(1)`` against H/d (d = 2r), the ratio of
   ``<rho>`` to the flat silo's and the Welch deviations from it;
e. the hopper: the same against the angle.

Figures: ``PREFIX_walls.png`` (``<rho>`` against D/d, log y, each wall type
with its best law; ``P(1)`` against D/d), ``PREFIX_shape.png`` (``<rho>
P(rho)`` against ``rho/<rho>``, one panel per wall type, one curve per
outlet, pooled seeds), ``PREFIX_obstacle.png`` and ``PREFIX_hopper.png``
(``<rho>`` and ``P(1)`` against H/d or the angle, the flat silo's interval as
a horizontal band).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy import stats

from fig4_fast import hole_stats, welch_summary  # scripts/fig4_fast.py, beside this script
from granclog import analysis as an
from granclog.analysis.tails import fit_tail
from scenes import scene_name, scene_runs   # scripts/scenes.py, beside this script

WALLS = ("periodic", "rough", "smooth")
#: obstacle heights (gap between the floor and the ring's lowest point) and hopper angles, as in the folder names
HEIGHTS = ("1.4142135623730951", "2.1213203435596424", "2.8284271247461903", "4.242640687119285",
           "5.656854249492381", "8.48528137423857")
ANGLES = ("30", "45", "60", "75")
#: the outlet of the obstacle and hopper studies, D/d = 2.5: their flat silo is rough/R=<FLAT_R>
FLAT_R = 1.7677669529663689
SKIP = " (stage not done: running or failed)"
COLORS = {"periodic": "C0", "rough": "C1", "smooth": "C2"}


def read(folder):
    """{R: hole_stats} of a sweep folder's finished runs ({} if it is missing), printing what was read."""
    folder = Path(folder)
    if not folder.is_dir():
        print(f"- `{folder}`: missing")
        return {}
    files = sorted(folder.rglob("*.h5"))
    by_r = scene_runs(folder)
    used = sum(len(v) for v in by_r.values())
    if not by_r:
        print(f"- `{folder}`: run files {len(files)}: 0 done, {len(files)} skipped{SKIP * bool(files)}")
        return {}
    c = next(iter(by_r.values()))[0].config
    sc, r = c["scene"], float(c["grains"]["radius"])
    what = [f"Ly {c['bin']['Ly']:g}", f"walls {sc['walls']}", f"delta {c['dynamics']['delta']:g}"]
    if sc["obstacle"]["diameter"]:
        what.append(f"obstacle H {sc['obstacle']['height']:.4g}, diameter {sc['obstacle']['diameter']:.4g}")
    if sc["hopper"]["angle_deg"]:
        what.append(f"hopper {sc['hopper']['angle_deg']:g} deg")
    holes = ", ".join(f"D/d {R / r:g}: {len(v)}" for R, v in sorted(by_r.items()))
    print(f"- `{folder}`: {scene_name(next(iter(by_r.values()))[0])}, {', '.join(what)}; run files {len(files)}: "
          f"{used} done, {len(files) - used} skipped{SKIP * (len(files) > used)}; seeds per outlet: {holes}")
    return {R: dict(hole_stats(runs), config=runs[0].config) for R, runs in by_r.items()}


def pm(mh, nd=3):
    return f"{mh[0]:.{nd}f} ± {mh[1]:.{nd}f}"


def welch_cells(s, ref):
    """Welch deviation of s from ref: relative for <rho> (in %), absolute for P(1)."""
    if ref is None or s["seeds"] < 2 or ref["seeds"] < 2:
        return "-", "-"
    d, h = welch_summary(*s["rho"], s["seeds"], *ref["rho"], ref["seeds"])
    m = ref["rho"][0]
    dp, hp = welch_summary(*s["p1"], s["seeds"], *ref["p1"], ref["seeds"])
    return f"{100 * d / m:+.1f} ± {100 * h / m:.1f}%", f"{dp:+.3f} ± {hp:.3f}"


def walls_table(walls):
    rows = ["| walls | D/d | seeds x aval | `<rho>` | ± % | `P(1)` | tau_int | wall s/seed "
            "| Δ`<rho>` vs periodic | Δ`P(1)` vs periodic |", "|" + "---|" * 10]
    for w, by_r in walls.items():
        for R, s in sorted(by_r.items()):
            drho, dp1 = ("(ref)", "(ref)") if w == "periodic" else welch_cells(s, walls.get("periodic", {}).get(R))
            m, h = s["rho"]
            rows.append(f"| {w} | {R / s['r']:g} | {s['seeds']} x {s['aval']} | {pm(s['rho'])} | {100 * h / m:.1f} "
                        f"| {pm(s['p1'])} | {s['tau']:.2f} | {s['wall']:.0f} | {drho} | {dp1} |")
    return "\n".join(rows)


def tail_table(walls):
    rows = ["| walls | D/d | pooled samples | max rho | xmin | n_tail | verdict | R | p "
            "| exp. 1/lam (grains) | 1/(lam `<rho>`) | power-law alpha |", "|" + "---|" * 12]
    for w, by_r in walls.items():
        for R, s in sorted(by_r.items()):
            x = s["pooled"]
            head = f"| {w} | {R / s['r']:g} | {x.size} ({s['seeds']} seeds) | {x.max():.0f} "
            try:
                t = fit_tail(x)
            except ValueError as exc:
                rows.append(head + f"| - | - | no fit ({exc}) | - | - | - | - | - |")
                continue
            L, Le = 1 / t.lam, t.lam_err / t.lam ** 2
            rows.append(head + f"| {t.xmin:g} | {t.n_tail} | {t.verdict} | {t.R:+.2f} | {t.p:.3f} | {L:.3g} ± {Le:.2g} "
                        f"| {L / s['rho'][0]:.3f} | {t.alpha:.2f} ± {t.alpha_err:.2f} |")
    return "\n".join(rows)


def law_fits(by_r):
    """{law: MeanLawFit} of <rho>(D/d) over the outlets of one wall type (points of two seeds or more)."""
    pts = [(R / s["r"], s["rho"][0], s["rho"][1] / stats.t.ppf(0.975, s["seeds"] - 1))
           for R, s in sorted(by_r.items()) if s["seeds"] >= 2]
    fits = {}
    if not pts:
        return fits
    x, y, err = map(np.array, zip(*pts))
    for law in an.MEAN_LAWS:
        try:
            fits[law] = an.fit_mean_law(x, y, err, law)
        except (ValueError, RuntimeError) as exc:
            fits[law] = exc
    return fits


def best_law(fits):
    ok = {k: f for k, f in fits.items() if not isinstance(f, Exception) and f.dof > 0}
    return min(ok, key=lambda k: ok[k].chi2 / ok[k].dof) if ok else None


def laws_table(walls):
    rows = ["| walls | points (D/d) | law | formula | parameters | chi^2/dof |", "|" + "---|" * 6]
    notes = []
    for w, by_r in walls.items():
        fits = law_fits(by_r)
        xs = ", ".join(f"{R / s['r']:g}" for R, s in sorted(by_r.items()) if s["seeds"] >= 2)
        for law, fit in fits.items():
            if isinstance(fit, Exception):
                rows.append(f"| {w} | {xs} | {law} | - | no fit ({fit}) | - |")
                continue
            pars = ", ".join(f"{k} = {v:.3g} ± {fit.errors[k]:.2g}" for k, v in fit.params.items())
            rows.append(f"| {w} | {xs} | {law} | {fit.formula} | {pars} | {fit.chi2:.1f}/{fit.dof} |")
        b = best_law(fits)
        if b is not None:
            ok = {k: f for k, f in fits.items() if not isinstance(f, Exception)}
            low = min(ok, key=lambda k: ok[k].chi2)
            notes.append(f"- {w}: lowest chi^2/dof: {b} ({fits[b].chi2:.1f}/{fits[b].dof})"
                         + ("" if low == b else f"; lowest chi^2: {low} ({ok[low].chi2:.1f}/{ok[low].dof})"))
    return "\n".join(rows + [""] + notes)


def scene_table(points, flat, label, unit, extra=(), flat_name=""):
    """points: [(x, stats)] against the flat silo's stats (or None), after the rows ``extra`` ([(name, stats)],
    other references, compared with it too); a note below where the bins or outlets of the points differ."""
    rows = [f"| {label} | seeds x aval | `<rho>` | ± % | `P(1)` | tau_int | `<rho>` / flat | Δ`<rho>` vs flat "
            f"| Δ`P(1)` vs flat | wall s/seed |", "|" + "---|" * 10]
    for x, s in [("flat silo", flat)] * (flat is not None) + list(extra) + points:
        m, h = s["rho"]
        if x == "flat silo":
            x = f"flat silo (Ly {flat['config']['bin']['Ly']:g}{', ' * bool(flat_name)}{flat_name})"
            ratio, (drho, dp1) = "1", ("(ref)", "(ref)")
        else:
            ratio = f"{m / flat['rho'][0]:.3f}" if flat is not None else "-"
            drho, dp1 = welch_cells(s, flat)
        xs = x if isinstance(x, str) else f"{x:g}{unit}"
        rows.append(f"| {xs} | {s['seeds']} x {s['aval']} | {pm(s['rho'])} | {100 * h / m:.1f} | {pm(s['p1'])} "
                    f"| {s['tau']:.2f} | {ratio} | {drho} | {dp1} | {s['wall']:.0f} |")
    if flat is not None and points:
        for what, key in (("Ly", lambda c: c["bin"]["Ly"]), ("R", lambda c: c["hole"]["R"])):
            own = sorted({key(s["config"]) for _, s in points})
            if own != [key(flat["config"])]:
                rows.append(f"\nnote: {what} differs: the flat silo's {key(flat['config']):g}, these runs' "
                            + ", ".join(f"{v:g}" for v in own))
    return "\n".join(rows)


def plt_():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def fig_walls(walls, path):
    plt = plt_()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4.2))
    shift = {"periodic": -0.03, "rough": 0.0, "smooth": 0.03}
    most = {}                      # the most seeds at each outlet, over the sides
    for by_r in walls.values():
        for R, s in by_r.items():
            most[R] = max(most.get(R, 0), s["seeds"])
    for w, by_r in walls.items():
        if not by_r:
            continue
        Rs = sorted(by_r)
        x = np.array([R / by_r[R]["r"] for R in Rs])
        c = COLORS.get(w)
        for ax, key in ((a1, "rho"), (a2, "p1")):
            y, h = (np.array([by_r[R][key][i] for R in Rs]) for i in (0, 1))
            ax.errorbar(x + shift.get(w, 0), y, yerr=h, fmt="o", ms=4, capsize=3, color=c, label=w)
            for xi, yi, R in zip(x, y, Rs):
                if by_r[R]["seeds"] < most[R]:  # fewer seeds than another side here (a study still running)
                    ax.annotate(f"{by_r[R]['seeds']} seeds", (xi, yi), textcoords="offset points", xytext=(-38, 4),
                                fontsize=7, color=c)
        fits = law_fits(by_r)
        b = best_law(fits)
        if b is not None:
            f = fits[b]
            xx = np.linspace(x.min() * 0.97, x.max() * 1.03, 200)
            a1.plot(xx, f(xx), "-", lw=1, color=c, label=f"{w}: {b} law, $\\chi^2$/dof {f.chi2:.1f}/{f.dof}")
    a1.set(yscale="log", xlabel="D/d = R/r", ylabel=r"$\langle\rho\rangle$",
           title=r"$\langle\rho\rangle$ (95% between seeds), best law")
    a2.set(xlabel="D/d = R/r", ylabel="P(1)", title="P(1) (95% between seeds)")
    a1.legend(fontsize=7)
    a2.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def fig_shape(walls, path):
    plt = plt_()
    present = [w for w, by_r in walls.items() if by_r]
    fig, axes = plt.subplots(1, max(len(present), 1), figsize=(4.3 * max(len(present), 1), 3.8),
                             squeeze=False, sharey=True)
    holes = sorted({R for w in present for R in walls[w]})  # one colour per outlet in every panel
    cmap = plt.get_cmap("viridis")
    for ax, w in zip(axes[0], present):
        by_r = walls[w]
        for R in sorted(by_r):
            s = by_r[R]
            m = s["pooled"].mean()
            xs, d, n = an.log_binned_density(s["pooled"])
            ok = n > 0
            ax.loglog(xs[ok] / m, m * d[ok], "o-", ms=2.5, lw=1, color=cmap(holes.index(R) / max(len(holes) - 1, 1)),
                      label=f"D/d = {R / s['r']:g} ({s['seeds']} x {s['aval']})")
        ax.set(title=f"{w} walls (pooled seeds)", xlabel=r"$\rho / \langle\rho\rangle$")
        ax.legend(fontsize=7)
    axes[0, 0].set_ylabel(r"$\langle\rho\rangle P(\rho)$")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def fig_scene(points, refs, path, xlabel, title):
    """``points`` [(x, stats)] against the reference bands ``refs`` [(label, stats)]: the first grey, the next
    outlined."""
    plt = plt_()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    x = np.array([p for p, _ in points], float)
    for ax, key, lab in zip(axes, ("rho", "p1"), (r"$\langle\rho\rangle$", "P(1)")):
        for i, (name, ref) in enumerate(refs):
            m, h = ref[key]
            if i == 0:
                ax.axhspan(m - h, m + h, color="0.85", lw=0, label=f"{name} (95%)")
                ax.axhline(m, color="0.5", lw=1)
            else:
                ax.axhspan(m - h, m + h, fill=False, ec="0.4", ls="--", lw=0.8, label=f"{name} (95%)")
        if points:
            y, h = (np.array([s[key][i] for _, s in points]) for i in (0, 1))
            ax.errorbar(x, y, yerr=h, fmt="o-", color="C1", ms=4, capsize=3, label=f"{title} (95% between seeds)")
            most = max(s["seeds"] for _, s in points)
            for xi, yi, (_, s) in zip(x, y, points):
                if s["seeds"] < most:  # a point of fewer seeds (a study still running) says so
                    ax.annotate(f"{s['seeds']} seeds", (xi, yi), textcoords="offset points", xytext=(5, 5), fontsize=7)
        ax.set(xlabel=xlabel, ylabel=lab, title=f"{title}: {lab}", yscale="log" if key == "rho" else "linear")
        if key == "rho":  # plain numbers on the log axis (not 3 x 10^1)
            from matplotlib.ticker import FuncFormatter
            ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
            ax.yaxis.set_minor_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", nargs="?", default="runs/walls", help="the folder of the sweep folders")
    ap.add_argument("--flat", default=None, metavar="FOLDER",
                    help="the flat silo's sweep folder, its outlet R = 1.76777 the baseline (default ROOT/rough)")
    ap.add_argument("--obstacle-flat", default=None, metavar="FOLDER",
                    help="the obstacle's baseline folder (default ROOT/obstacle_none if there, else --flat's: "
                         "a silo_obstacle sweep with --set scene.obstacle.diameter=0.0, in the obstacle's bin)")
    ap.add_argument("-o", "--out", default="docs/figures/silos", help="figure prefix (PREFIX_walls.png, ...)")
    a = ap.parse_args(argv)
    root = Path(a.root)

    print("Folders read:\n")
    walls = {}
    for w in WALLS:
        by_r = read(root / w)
        for R, s in read(root / f"{w}_R4").items():
            if R in by_r:
                print(f"  ({w}_R4: D/d {R / s['r']:g} is also in {w}/; {w}/'s is used)")
            else:
                by_r[R] = s
        walls[w] = by_r

    def folders(prefix, names):  # the expected folders, then any other of the same kind
        expected = [root / f"{prefix}{n}" for n in names]
        return expected + sorted(p for p in root.glob(prefix + "*") if p.is_dir() and p not in expected)

    obst_f, hop_f = folders("obstacle_h", HEIGHTS), folders("hopper_", ANGLES)
    obstacle = [s for f in obst_f for s in read(f).values()]
    if any(not s["config"]["scene"]["obstacle"]["diameter"] for s in obstacle):
        print("  (runs without an obstacle among the obstacle folders are left out: a baseline, for --obstacle-flat)")
        obstacle = [s for s in obstacle if s["config"]["scene"]["obstacle"]["diameter"]]
    hopper = [s for f in hop_f for s in read(f).values()]
    flats, read_flat = {}, {root / w: walls[w] for w in WALLS}  # a wall folder is not read twice
    flat_f = {"hopper": Path(a.flat) if a.flat else root / "rough"}
    flat_f["obstacle"] = (Path(a.obstacle_flat) if a.obstacle_flat else root / "obstacle_none"
                          if (root / "obstacle_none").is_dir() else flat_f["hopper"])
    for key, f in flat_f.items():
        if f not in read_flat:
            read_flat[f] = read(f)
        flats[key] = read_flat[f].get(FLAT_R)
        if flats[key] is None:
            print(f"- the flat silo of the {key}, `{f}/R={FLAT_R!r}`: missing (no baseline)")
    seen = ({root / w for w in WALLS} | {root / f"{w}_R4" for w in WALLS} | set(obst_f) | set(hop_f)
            | set(flat_f.values()))
    other = sorted(p.name for p in root.iterdir() if p.is_dir() and p not in seen) if root.is_dir() else []
    if other:
        print(f"- not read (not a folder of this study): {', '.join(other)}")

    obstacle = sorted(((s["config"]["scene"]["obstacle"]["height"] / (2 * s["r"]), s) for s in obstacle),
                      key=lambda p: p[0])
    hopper = sorted(((s["config"]["scene"]["hopper"]["angle_deg"], s) for s in hopper), key=lambda p: p[0])

    print("\n(a) The outflow per wall type and outlet D/d = R/r: means and 95% t intervals between seeds; "
          "Δ: unpaired (Welch), between seeds, relative for `<rho>`, absolute for `P(1)`\n")
    print(walls_table(walls))
    print("\n(b) The tail of P(rho), pooled rho samples of all seeds (pooled for the shape only; the intervals "
          "elsewhere are between seeds): fit_tail's power law against exponential above xmin (R > 0 favours the "
          "power law; p treats the pooled avalanches as independent)\n")
    print(tail_table(walls))
    print("\n(c) The three laws of `<rho>`(D/d) per wall type, weighted by the between-seed intervals "
          "(1 sigma = half-width / t)\n")
    print(laws_table(walls))
    print("\n(d) An obstacle above the outlet (D/d = 2.5, ring diameter 2R, rough walls) against H/d, d = 2r, "
          f"against the flat silo `{flat_f['obstacle']}/R={FLAT_R!r}` (the same outlet, no obstacle); "
          "Δ: unpaired (Welch), between seeds\n")
    other_flat = ([(f"flat silo (Ly {flats['hopper']['config']['bin']['Ly']:g}, {flat_f['hopper'].name}/)",
                    flats["hopper"])] if flat_f["obstacle"] != flat_f["hopper"] and flats["hopper"] else [])
    print(scene_table(obstacle, flats["obstacle"], "H/d", "", other_flat, f"{flat_f['obstacle'].name}/"))
    print("\n(e) A hopper (D/d = 2.5, rough walls) against its angle to the horizontal, against the flat silo "
          f"`{flat_f['hopper']}/R={FLAT_R!r}`; Δ: unpaired (Welch), between seeds\n")
    print(scene_table(hopper, flats["hopper"], "angle", "°", (), f"{flat_f['hopper'].name}/"))

    if a.out:
        out = Path(a.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        fig_walls(walls, out.with_name(out.name + "_walls.png"))
        fig_shape(walls, out.with_name(out.name + "_shape.png"))
        def band(k):
            st = flats[k]
            return [] if st is None else [(f"flat silo, D/d 2.5, Ly {st['config']['bin']['Ly']:g} "
                                           f"({flat_f[k].name}/)", st)]

        fig_scene(obstacle, band("obstacle") + (band("hopper") if flat_f["obstacle"] != flat_f["hopper"] else []),
                  out.with_name(out.name + "_obstacle.png"), "H/d (gap under the obstacle, d = 2r)", "obstacle")
        fig_scene(hopper, band("hopper"),
                  out.with_name(out.name + "_hopper.png"), "hopper angle to the horizontal (deg)", "hopper")
        print("\nfigures: " + ", ".join(str(out.with_name(out.name + s)) for s in
                                       ("_walls.png", "_shape.png", "_obstacle.png", "_hopper.png")))
    return dict(walls=walls, obstacle=obstacle, hopper=hopper, flat=flats["hopper"], obstacle_flat=flats["obstacle"])


if __name__ == "__main__":
    main()
