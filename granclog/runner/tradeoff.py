"""Speed against accuracy: the trade in the step ``delta`` and the tolerance ``epsilon``.

``run_tradeoff`` deposits ONE initial pile (the config's seed; BDRM deposition
is event driven and does not depend on ``delta``), then for every setting
``(delta, epsilon)`` rebuilds an engine from that same deposited state
(``Engine.from_state``, which rebuilds the cell grid for the setting's epsilon),
opens the hole, runs the burn-in and ``K`` measured avalanches. The settings run
on a Dask ``LocalCluster`` (processes, one thread each, ``NUMBA_NUM_THREADS=1``)
when more than one core is available and there is more than one setting,
otherwise serially.

Statistics (see ``docs/tradeoff.md``):

- the measurement is split into ``B`` consecutive batches of avalanches; per
  batch the worker records its wall time, grain moves, the displacement
  histogram increment, the summed contact-angle histogram of the configurations
  sampled in it, and per sample the packing fraction;
- per-avalanche series (``rho``, ``P(1)``) and per-sample series (packing
  fraction) get a batch-means CI (``analysis.runs_mean_ci``);
- histogram-derived quantities (median ``Δs``, ``P(phi)`` distances) and the
  cost get a bootstrap over the batches (batches are long compared with the
  correlation time of the outflow, so they are treated as independent);
- the tail exponent is the maximum-likelihood power law (``analysis.fit_tail``)
  above a common ``xmin`` (estimated on the finest setting), with its standard
  error; the exponential rate of the alternative is reported too;
- each scalar observable is compared with the finest setting (smallest delta,
  smallest epsilon) and with a ``delta -> 0`` limit: a weighted straight-line
  fit in ``delta`` over the finest (up to) three deltas of the same epsilon.
  "Agrees" means ``|x - ref| <= 1.96 sqrt(se_x^2 + se_ref^2)``, with the
  standard errors taken as the 95% CI half-width / 1.96;
- the ``P(phi)`` distance to the finest setting is compared with its noise
  level: the 95th percentile of a permutation null (the batches of the two
  settings pooled and dealt at random into two groups); it agrees when the
  distance is below that level.
"""
from __future__ import annotations

import csv
import math
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from .. import analysis as an
from ..engine import Engine, EngineParams, MeasureSpec
from ..errors import ConfigError, EngineError
from ..measure.configuration import packing_fraction

Z95 = 1.959963984540054
N_BOOT = 1000
MAX_BATCHES = 20
ANGLE_EVERY = 10          # avalanches between contact-angle / packing samples
EXTRAP_POINTS = 3         # finest deltas used for the delta -> 0 line

#: scalar observables compared with the references: (column stem, label)
SCALARS = (("mean_rho", "<rho>"), ("p1", "P(rho=1)"), ("alpha", "tail alpha"),
           ("phi", "packing fraction"), ("median_ds", "median ds"))

COLUMNS = (
    ["delta", "epsilon", "burnin", "avalanches", "batches", "truncated", "wall_s",
     "s_per_aval", "s_per_aval_lo", "s_per_aval_hi", "cpu_per_aval", "cpu_per_aval_lo",
     "cpu_per_aval_hi", "moves_per_aval", "ns_per_move",
     "ns_per_move_lo", "ns_per_move_hi",
     "mean_rho", "mean_rho_lo", "mean_rho_hi", "p1", "p1_lo", "p1_hi",
     "alpha", "alpha_lo", "alpha_hi", "tail_xmin", "tail_n", "tail_lam", "tail_lam_err",
     "tail_R", "tail_p", "tail_verdict",
     "phi", "phi_lo", "phi_hi", "phi_samples",
     "l1_phi", "l1_phi_lo", "l1_phi_hi", "l1_phi_raw", "l1_noise", "angle_contacts",
     "median_ds", "median_ds_lo", "median_ds_hi", "ds_nonzero", "ds_zero"]
    + [f"{s}_{k}" for s, _ in SCALARS for k in ("vs_finest", "extrap", "extrap_err", "vs_extrap")]
    + ["l1_ok", "agrees"]
)


# ----------------------------------------------------------------- one setting

def _batches(K: int) -> list[int]:
    """Sizes of the measurement batches: about MAX_BATCHES, at least 2 (if K >= 2)."""
    B = max(1, min(MAX_BATCHES, K // 5 if K >= 10 else min(2, K)))
    return [len(a) for a in np.array_split(np.arange(K), B)]


def _burn_in(eng: Engine, burnin: int, burnin_outflow: int) -> int:
    """Run the opening flow and the burn-in; returns the avalanches run after the opening."""
    eng.open_hole()
    out0, n = eng.counters["outflow"], 0
    while n < burnin or eng.counters["outflow"] - out0 < burnin_outflow:
        eng.avalanche()
        n += 1
    return n


def run_setting(params: EngineParams, seed: int, measure: MeasureSpec, state: dict,
                burnin: int, burnin_outflow: int, K: int) -> dict:
    """Burn-in and K measured avalanches of one setting from a deposited state.

    Returns the raw per-avalanche records and per-batch data (plain numpy).
    """
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    import warnings

    t_start = time.perf_counter()
    eng = Engine.from_state(params, seed, measure, state)
    if eng.opened or eng.n_deposited != params.N:
        raise EngineError("the tradeoff needs a fully deposited state with the hole still closed")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # truncations are counted below
        nb = _burn_in(eng, burnin, burnin_outflow)
        t_burn = time.perf_counter() - t_start
        eng.begin_measurement()
        sizes = _batches(K)
        rho, trunc = np.zeros(K, np.int64), np.zeros(K, np.int64)
        b_wall, b_moves = np.zeros(len(sizes)), np.zeros(len(sizes), np.int64)
        b_cpu = np.zeros(len(sizes))
        nang = int(round(360.0 / measure.angle_bin_deg))
        b_ang = np.zeros((len(sizes), nang), np.int64)
        h0 = eng.histograms()
        nds = h0["disp_s"].size
        b_ds = np.zeros((len(sizes), nds), np.int64)
        b_dz = np.zeros(len(sizes), np.int64)
        phi_s, phi_batch = [], []
        prev_s, prev_z = h0["disp_s"], int(h0["disp_zero"][0])
        k = 0
        for b, m in enumerate(sizes):
            t0, c0, mv0 = time.perf_counter(), time.process_time(), eng.counters["moves"]
            for j in range(m):
                rec = eng.avalanche()
                rho[k], trunc[k] = rec.rho, rec.truncated
                k += 1
                if (j + 1) % ANGLE_EVERY == 0 or j == m - 1:
                    b_ang[b] += eng.contact_angle_counts()
                    phi_s.append(packing_fraction(eng.positions, params.Lx, params.radius))
                    phi_batch.append(b)
            b_wall[b] = time.perf_counter() - t0
            b_cpu[b] = time.process_time() - c0
            b_moves[b] = eng.counters["moves"] - mv0
            h = eng.histograms()
            b_ds[b] = h["disp_s"] - prev_s
            b_dz[b] = int(h["disp_zero"][0]) - prev_z
            prev_s, prev_z = h["disp_s"], int(h["disp_zero"][0])
    pos = eng.positions
    return {"delta": params.delta, "epsilon": params.epsilon, "burnin": nb, "K": K,
            "rho": rho, "truncated": trunc, "batch_sizes": np.array(sizes),
            "batch_wall": b_wall, "batch_cpu": b_cpu, "batch_moves": b_moves, "batch_angles": b_ang,
            "batch_ds": b_ds, "batch_dzero": b_dz, "disp_edges": h0["disp_edges"],
            "phi": np.array(phi_s), "phi_batch": np.array(phi_batch),
            "burnin_wall": t_burn, "finite": bool(np.all(np.isfinite(pos)))}


# ----------------------------------------------------------------- statistics

def hist_median(edges, counts) -> float:
    """Median of the samples of a histogram, interpolated log-linearly inside its bin
    (linearly when the bin's lower edge is 0)."""
    c = np.asarray(counts, dtype=float)
    tot = c.sum()
    if tot <= 0:
        return float("nan")
    cdf = np.cumsum(c)
    i = int(np.searchsorted(cdf, 0.5 * tot))
    below = cdf[i - 1] if i > 0 else 0.0
    f = (0.5 * tot - below) / c[i]
    lo, hi = float(edges[i]), float(edges[i + 1])
    if lo > 0:
        return float(lo * (hi / lo) ** f)
    return float(lo + f * (hi - lo))


def _batch_boot(n_batches: int, stat, n_boot=N_BOOT, seed=0):
    """(estimate, lo, hi) of stat(index array) by resampling batches with replacement."""
    rng = np.random.default_rng(seed)
    idx = np.arange(n_batches)
    est = float(stat(idx))
    if n_batches < 2:
        return est, float("nan"), float("nan")
    vals = np.array([stat(rng.integers(0, n_batches, n_batches)) for _ in range(n_boot)])
    vals = vals[np.isfinite(vals)]
    if vals.size == 0:
        return est, float("nan"), float("nan")
    lo, hi = np.quantile(vals, [0.025, 0.975])
    return est, float(lo), float(hi)


def _ci(x):
    """Mean of a correlated series with its batch-means CI (analysis.runs_mean_ci)."""
    x = np.asarray(x, dtype=float)
    if x.size < 2:
        v = float(np.mean(x)) if x.size else float("nan")
        return v, float("nan"), float("nan")
    m, lo, hi, _, _ = an.runs_mean_ci([x])
    return m, lo, hi


def _se(lo, hi):
    return (hi - lo) / (2 * Z95)


def _agree(x, sx, y, sy) -> bool:
    if not all(map(math.isfinite, (x, sx, y, sy))):
        return False
    return abs(x - y) <= Z95 * math.hypot(sx, sy) + 1e-15


def summarise(raws: list[dict], replicate: dict | None = None) -> list[dict]:
    """Table rows (one per setting, in the order of ``raws``) from the raw results.

    ``replicate``: a second run of the finest setting with another seed from the
    same deposit. When given, the noise level of the ``P(phi)`` distance is the
    distance between the two runs of the finest setting (between-run noise, which
    the within-run permutation null misses when the pile changes slowly), and a
    setting's ``P(phi)`` agrees when its distance's CI reaches down to that level.
    """
    finest = min(raws, key=lambda r: (r["delta"], r["epsilon"]))
    fi = raws.index(finest)
    # common xmin for the tail: estimated on the finest setting
    try:
        xmin_common = an.fit_tail(finest["rho"], discrete=True).xmin
    except ValueError:
        xmin_common = None
    ang_f = finest["batch_angles"]
    rows = []
    for r in raws:
        row = {"delta": r["delta"], "epsilon": r["epsilon"], "burnin": r["burnin"],
               "avalanches": r["K"], "batches": len(r["batch_sizes"]),
               "truncated": int(r["truncated"].sum())}
        sizes, wall, moves = r["batch_sizes"], r["batch_wall"], r["batch_moves"]
        nb = len(sizes)
        row["wall_s"] = float(wall.sum() + r["burnin_wall"])
        row["s_per_aval"], row["s_per_aval_lo"], row["s_per_aval_hi"] = _batch_boot(
            nb, lambda i: wall[i].sum() / sizes[i].sum())
        cpu = r["batch_cpu"]
        row["cpu_per_aval"], row["cpu_per_aval_lo"], row["cpu_per_aval_hi"] = _batch_boot(
            nb, lambda i: cpu[i].sum() / sizes[i].sum())
        row["moves_per_aval"] = float(moves.sum() / sizes.sum())
        row["ns_per_move"], row["ns_per_move_lo"], row["ns_per_move_hi"] = _batch_boot(
            nb, lambda i: 1e9 * cpu[i].sum() / max(1, moves[i].sum()))
        rho = r["rho"]
        row["mean_rho"], row["mean_rho_lo"], row["mean_rho_hi"] = _ci(rho)
        row["p1"], row["p1_lo"], row["p1_hi"] = _ci(np.asarray(rho) == 1)
        try:
            tf = an.fit_tail(rho, discrete=True, xmin=xmin_common)
            row.update(alpha=tf.alpha, alpha_lo=tf.alpha - Z95 * tf.alpha_err,
                       alpha_hi=tf.alpha + Z95 * tf.alpha_err, tail_xmin=tf.xmin, tail_n=tf.n_tail,
                       tail_lam=tf.lam, tail_lam_err=tf.lam_err, tail_R=tf.R, tail_p=tf.p,
                       tail_verdict=tf.verdict)
        except ValueError as exc:
            nan = float("nan")
            row.update(alpha=nan, alpha_lo=nan, alpha_hi=nan, tail_xmin=nan, tail_n=0,
                       tail_lam=nan, tail_lam_err=nan, tail_R=nan, tail_p=nan,
                       tail_verdict=f"no fit: {exc}")
        phi = r["phi"]
        row["phi"], row["phi_lo"], row["phi_hi"] = _ci(phi)
        row["phi_samples"] = int(phi.size)
        ang = r["batch_angles"]
        row["angle_contacts"] = int(ang.sum())
        (row["l1_phi"], row["l1_phi_lo"], row["l1_phi_hi"], row["l1_noise"],
         row["l1_phi_raw"]) = _l1_stats(
            ang, ang_f, same=r is finest)
        ds, edges = r["batch_ds"], r["disp_edges"]
        row["median_ds"], row["median_ds_lo"], row["median_ds_hi"] = _batch_boot(
            nb, lambda i: hist_median(edges, ds[i].sum(0)))
        row["ds_nonzero"], row["ds_zero"] = int(ds.sum()), int(r["batch_dzero"].sum())
        rows.append(row)
    if replicate is not None:
        rep = an.l1_distance(replicate["batch_angles"].sum(0), ang_f.sum(0))
        for row in rows:
            row["l1_noise"] = rep
            row["l1_ok"] = bool(row["l1_phi_lo"] <= rep)
    else:
        for row in rows:
            row["l1_ok"] = bool(math.isfinite(row["l1_noise"])
                                and row["l1_phi_raw"] <= row["l1_noise"])
    _compare(rows, fi)
    return rows


def _l1_stats(ang, ang_f, same: bool, n_boot=N_BOOT, seed=1):
    """L1 distance of P(phi) (batch-summed angle histograms) to the finest setting's.

    Returns (estimate, lo, hi, noise, raw). ``raw`` is the plain distance of the
    two histograms, ``estimate`` its bootstrap bias-corrected value
    ``2 raw - mean(bootstrap)`` (clipped at 0). The CI is the basic bootstrap interval over
    batches of both settings (the percentile interval is biased upwards: resampling
    adds noise to a distance), clipped at 0. ``noise`` is the 95th percentile of
    the permutation null: the batches of both settings pooled and dealt at random
    into two groups of the original sizes. For the finest setting itself the
    estimate is 0 and the noise is the same null built from random halves of its
    own batches, scaled by 1/sqrt(2) to full size.
    """
    rng = np.random.default_rng(seed)
    na, nf = len(ang), len(ang_f)
    if same:
        if nf < 2:
            return 0.0, 0.0, 0.0, float("nan"), 0.0
        null = []
        for _ in range(n_boot):
            p = rng.permutation(nf)
            null.append(an.l1_distance(ang_f[p[:nf // 2]].sum(0), ang_f[p[nf // 2:]].sum(0)))
        return 0.0, 0.0, 0.0, float(np.quantile(null, 0.95) / math.sqrt(2)), 0.0
    est = an.l1_distance(ang.sum(0), ang_f.sum(0))
    boots = [an.l1_distance(ang[rng.integers(0, na, na)].sum(0),
                            ang_f[rng.integers(0, nf, nf)].sum(0)) for _ in range(n_boot)]
    qlo, qhi = np.quantile(boots, [0.025, 0.975])
    pool = np.concatenate([ang, ang_f])
    null = []
    for _ in range(n_boot):
        p = rng.permutation(na + nf)
        null.append(an.l1_distance(pool[p[:na]].sum(0), pool[p[na:]].sum(0)))
    bc = max(0.0, 2 * est - float(np.mean(boots)))   # bias-corrected estimate
    return (bc, max(0.0, 2 * est - float(qhi)), max(0.0, 2 * est - float(qlo)),
            float(np.quantile(null, 0.95)), est)


def _compare(rows: list[dict], fi: int) -> None:
    """Add the vs-finest and vs-(delta -> 0) columns and the overall verdict."""
    f = rows[fi]
    for stem, _ in SCALARS:
        sf = _se(f[f"{stem}_lo"], f[f"{stem}_hi"])
        # delta -> 0 line per epsilon, over the finest EXTRAP_POINTS deltas
        ext = {}
        for eps in sorted({r["epsilon"] for r in rows}):
            pts = sorted((r for r in rows if r["epsilon"] == eps), key=lambda r: r["delta"])
            pts = [r for r in pts[:EXTRAP_POINTS]
                   if math.isfinite(r[stem]) and _se(r[f"{stem}_lo"], r[f"{stem}_hi"]) > 0]
            if len({r["delta"] for r in pts}) >= 2:
                fit = an.fit_linear([r["delta"] for r in pts], [r[stem] for r in pts],
                                    [_se(r[f"{stem}_lo"], r[f"{stem}_hi"]) for r in pts])
                ext[eps] = (fit.intercept, fit.intercept_err)
        for r in rows:
            s = _se(r[f"{stem}_lo"], r[f"{stem}_hi"])
            r[f"{stem}_vs_finest"] = True if r is f else _agree(r[stem], s, f[stem], sf)
            e, ee = ext.get(r["epsilon"], (float("nan"), float("nan")))
            r[f"{stem}_extrap"], r[f"{stem}_extrap_err"] = e, ee
            r[f"{stem}_vs_extrap"] = _agree(r[stem], s, e, ee)
    for r in rows:
        r["agrees"] = bool(r["l1_ok"] and all(r[f"{s}_vs_finest"] and r[f"{s}_vs_extrap"]
                                              for s, _ in SCALARS))


def choose_default(rows: list[dict]) -> dict | None:
    """The cheapest setting (CPU seconds per avalanche) that agrees with every reference."""
    ok = [r for r in rows if r["agrees"]]
    return min(ok, key=lambda r: r["cpu_per_aval"]) if ok else None


# ----------------------------------------------------------------- output

def _fmt(v) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def format_table(rows: list[dict]) -> str:
    """A compact fixed-width table of the main columns (value [lo, hi])."""
    head = ["delta", "eps", "K", "cpu ms/aval", "moves/aval", "ns/move", "<rho>", "P(1)", "alpha(xmin)",
            "phi", "L1 P(phi)", "median ds", "agrees"]

    def ci(r, s, fmt="{:.3g}", scale=1.0):
        return (fmt.format(r[s] * scale) + " [" + fmt.format(r[f"{s}_lo"] * scale) + ","
                + fmt.format(r[f"{s}_hi"] * scale) + "]")

    lines = []
    for r in rows:
        lines.append([_fmt(r["delta"]), _fmt(r["epsilon"]), str(r["avalanches"]),
                      ci(r, "cpu_per_aval", "{:.1f}", 1e3), f"{r['moves_per_aval']:.4g}",
                      ci(r, "ns_per_move", "{:.0f}"),
                      ci(r, "mean_rho"), ci(r, "p1"),
                      ci(r, "alpha") + f"({_fmt(r['tail_xmin'])},n={r['tail_n']})",
                      ci(r, "phi", "{:.4f}"), ci(r, "l1_phi") + f"/{r['l1_noise']:.3g}",
                      ci(r, "median_ds"), _fmt(r["agrees"])])
    w = [max(len(h), *(len(l[i]) for l in lines)) for i, h in enumerate(head)]
    out = ["  ".join(h.ljust(w[i]) for i, h in enumerate(head))]
    out += ["  ".join(c.ljust(w[i]) for i, c in enumerate(l)) for l in lines]
    return "\n".join(out)


def markdown_table(rows: list[dict]) -> str:
    """The main columns as a Markdown table (value [95% CI])."""
    def ci(r, s, fmt="{:.3g}", scale=1.0):
        return (fmt.format(r[s] * scale) + " [" + fmt.format(r[f"{s}_lo"] * scale) + ", "
                + fmt.format(r[f"{s}_hi"] * scale) + "]")

    def flag(r, s):
        return ("" if r[f"{s}_vs_extrap"] else "✗") + ("" if r[f"{s}_vs_finest"] else "†")

    head = ["delta", "eps", "CPU ms/aval", "moves/aval", "ns/move", "<rho>", "P(rho=1)",
            "alpha (n_tail)", "phi", "L1 P(phi) (noise)", "median Δs", "agrees"]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in sorted(rows, key=lambda r: (r["epsilon"], -r["delta"])):
        out.append("| " + " | ".join([
            f"{r['delta']:g}", f"{r['epsilon']:g}", ci(r, "cpu_per_aval", "{:.0f}", 1e3),
            f"{r['moves_per_aval']:.3g}", ci(r, "ns_per_move", "{:.0f}"),
            ci(r, "mean_rho") + flag(r, "mean_rho"), ci(r, "p1") + flag(r, "p1"),
            ci(r, "alpha") + f" ({r['tail_n']})" + flag(r, "alpha"),
            ci(r, "phi", "{:.4f}") + flag(r, "phi"),
            f"{r['l1_phi']:.3f} [{r['l1_phi_lo']:.3f}, {r['l1_phi_hi']:.3f}] ({r['l1_noise']:.3f})"
            + ("" if r["l1_ok"] else "✗"),
            ci(r, "median_ds") + flag(r, "median_ds"), "yes" if r["agrees"] else "no"]) + " |")
    return "\n".join(out)


def write_csv(rows: list[dict], path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({k: r[k] for k in COLUMNS})


def read_csv(path: Path) -> list[dict]:
    """Rows of a tradeoff CSV with numbers parsed back."""
    out = []
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            row = {}
            for k, v in r.items():
                if v in ("True", "False"):
                    row[k] = v == "True"
                else:
                    try:
                        row[k] = int(v)
                    except ValueError:
                        try:
                            row[k] = float(v)
                        except ValueError:
                            row[k] = v
            out.append(row)
    return out


def load_raw(path) -> dict:
    """One setting's raw data as saved by ``run_tradeoff`` (for ``summarise``)."""
    with np.load(path) as z:
        d = {k: z[k] for k in z.files}
    for k in ("delta", "epsilon", "burnin_wall"):
        d[k] = float(d[k])
    for k in ("burnin", "K"):
        d[k] = int(d[k])
    d["finite"] = bool(d["finite"])
    return d


def plot_tradeoff(rows: list[dict], path: Path) -> Path:
    """Cost (CPU s per avalanche) against the error of each observable (vs delta -> 0)."""
    from ..plot.tradeoff import fig_tradeoff   # granclog.plot is the only package that imports matplotlib
    return fig_tradeoff(rows, path, list(SCALARS) + [("l1_phi", "L1 of P(phi) to finest")])


# ----------------------------------------------------------------- driver

def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def check_compatible(state: dict, params: EngineParams) -> None:
    """The deposited state must fit the setting: N grains, no pair closer than 2r - epsilon."""
    from scipy.spatial import cKDTree

    pos = np.asarray(state["positions"], dtype=float)
    if pos.shape != (params.N, 2) or int(state["scalars"][0]) != params.N:
        raise EngineError(f"deposited state holds {pos.shape[0]} grains, the setting needs {params.N}")
    if int(state["scalars"][1]):
        raise EngineError("deposited state has the hole open already")
    if not np.all(np.isfinite(pos)):
        raise EngineError("deposited state holds non-finite positions")
    if params.N > 1:
        tree = cKDTree(np.column_stack([pos[:, 0] % params.Lx, pos[:, 1]]),
                       boxsize=[params.Lx, 1e12])
        d, _ = tree.query(tree.data, k=2)
        dmin = float(d[:, 1].min())
        if dmin < 2 * params.radius - params.epsilon:
            raise EngineError(f"deposited state has a pair at distance {dmin!r} < 2r - epsilon "
                              f"for epsilon = {params.epsilon}")


def run_tradeoff(cfg, deltas, epsilons, avalanches=None, out: Path | None = None,
                 burnin: int | None = None, workers: int | None = None, quiet: bool = False,
                 replicate: bool = False):
    """Measure the speed/accuracy trade over ``deltas x epsilons``; returns the table rows.

    ``avalanches`` (K) defaults to ``protocol.avalanches``, ``burnin`` (avalanches
    after the opening flow) to ``protocol.burnin_avalanches``; the outflow burn-in
    ``protocol.burnin_outflow`` applies too. ``workers`` (default: the available
    cores, at most one per setting) > 1 runs the settings on a Dask LocalCluster.
    ``replicate`` runs the finest setting a second time (seed + 1) to measure the
    between-run noise of the ``P(phi)`` distance (see ``summarise``).
    Prints the table; with ``out`` writes the CSV there, the plot next to it
    (``<stem>.png``) and the raw data of each setting as it finishes
    (``<stem>_raw_<i>.npz``, ``load_raw`` reads them back).
    """
    base = cfg.engine_params()
    measure = replace(cfg.measure_spec(), displacements=True)
    K = int(cfg.protocol.avalanches if avalanches is None else avalanches)
    nburn = int(cfg.protocol.burnin_avalanches if burnin is None else burnin)
    bout = int(cfg.protocol.burnin_outflow)
    if K < 2:
        raise ConfigError("protocol.avalanches", "the tradeoff needs at least 2 measured avalanches")
    settings = []
    for d in deltas:
        for e in epsilons:
            p = replace(base, delta=float(d), epsilon=float(e))
            p.validate()
            settings.append(p)
    if not settings:
        raise ConfigError("dynamics.delta", "no settings to run")
    # one deposited pile for every setting (deposition does not depend on delta)
    dep = Engine(base, cfg.seed, measure)
    dep.deposit(base.N)
    state = dep.state_dict()
    for p in settings:
        check_compatible(state, p)
    seeds = [cfg.seed] * len(settings)
    if replicate:
        fi = min(range(len(settings)), key=lambda i: (settings[i].delta, settings[i].epsilon))
        settings.append(settings[fi])
        seeds.append(cfg.seed + 1)
    # most expensive first, for load balance
    order = sorted(range(len(settings)), key=lambda i: settings[i].delta)
    nworkers = min(len(settings), _cores() if workers is None else max(1, int(workers)))
    log = (lambda *a: None) if quiet else (lambda msg: print(msg, file=sys.stderr, flush=True))
    raws: list[dict | None] = [None] * len(settings)
    t0 = time.perf_counter()

    def keep(i):  # raw data of each finished setting, so that a cut run loses nothing
        if out is not None:
            Path(out).parent.mkdir(parents=True, exist_ok=True)
            np.savez_compressed(Path(out).with_name(f"{Path(out).stem}_raw_{i}.npz"),
                                **{k: np.asarray(v) for k, v in raws[i].items()})
        log(f"tradeoff: delta={settings[i].delta:g} eps={settings[i].epsilon:g} done "
            f"({time.perf_counter() - t0:.0f} s)")

    if nworkers > 1 and len(settings) > 1:
        os.environ["NUMBA_NUM_THREADS"] = "1"
        from dask.distributed import Client, LocalCluster, as_completed

        with LocalCluster(n_workers=nworkers, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster, Client(cluster) as client:
            fstate = client.scatter(state, broadcast=True)
            futs = {client.submit(run_setting, settings[i], seeds[i], measure, fstate, nburn,
                                  bout, K, pure=False): i for i in order}
            for fut in as_completed(futs):
                i = futs[fut]
                raws[i] = fut.result()
                keep(i)
    else:
        for i in order:
            raws[i] = run_setting(settings[i], seeds[i], measure, state, nburn, bout, K)
            keep(i)
    for r in raws:
        if not r["finite"]:
            raise EngineError(f"non-finite positions at delta={r['delta']} epsilon={r['epsilon']}")
    rep = raws.pop() if replicate else None
    rows = summarise(raws, replicate=rep)
    print(format_table(rows))
    best = choose_default(rows)
    print("cheapest setting agreeing with the references: "
          + (f"delta={best['delta']:g}, epsilon={best['epsilon']:g}" if best else "none (cannot tell)"))
    if out is not None:
        out = Path(out)
        write_csv(rows, out)
        plot_tradeoff(rows, out.with_suffix(".png"))
    return rows
