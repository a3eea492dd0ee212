"""granclog plot where it used to mislead or fall short: progress on stderr, a
reused figure folder, a folder without run files, unreadable tick labels of the
tradeoff figure, the hole-width line of the arch figure."""

import io
import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from granclog import plot as gp
from granclog.analysis.summary import arches
from granclog.errors import FileFormatError
from granclog.plot import laws as laws_module
from granclog.plot.arches import arches_figure
from granclog.plot.tradeoff import tradeoff_figure
from tests.conftest import snapshot_dir
from tests.test_plot import fake_run


def _sweep(root, N=300, Lx=20.0, Rs=(1.0, 1.5), seeds=(1,), arches=False, **kw):
    """A sweep folder of empty *.h5 files and a loader that returns fake runs for them."""
    kw.setdefault("displacements", False)
    kw.setdefault("angles", False)
    fakes = {}
    for R in Rs:
        for s in seeds:
            p = root / f"R={R:g}" / f"seed={s}.h5"
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_bytes(b"")
            run = fake_run(N=N, Lx=Lx, R=R, seed=s, n_aval=400, path=str(p), **kw)
            if arches:
                rng = np.random.default_rng(s)
                run.observables["arch_size"] = 2 + rng.poisson(2 * R, 400)
                run.observables["arch_span"] = 2 * R + rng.random(400)
            fakes[p.resolve()] = run
    return root, (lambda path: fakes[Path(path).resolve()])


# ---------------------------------------------------------------- 1. progress

@pytest.mark.parametrize("slow", [False, True], ids=["fast", "slow"])
def test_progress_lines_on_stderr_when_not_quiet(tmp_path, capsys, monkeypatch, slow):
    """Not a terminal: a line per stage (every ~10 s, and at the end), on stderr only.
    ("slow": as on a loaded machine, where ~10 s pass between steps, a line per step.)"""
    if slow:
        from granclog.progress import Progress

        init = Progress.__init__
        monkeypatch.setattr(Progress, "__init__", lambda self, *a, **k: init(self, *a, **{**k, "log_every": 0}))
    sweep, loader = _sweep(tmp_path / "sweep", Rs=(1.0, 1.5, 2.0))
    out = gp.plot_paths([sweep], tmp_path / "figs", loader=loader, quiet=False)
    cap = capsys.readouterr()
    assert out and cap.out == ""
    assert "granclog: loading run files: 3/3 file" in cap.err
    # the last line of the stage is its final count (a slow machine logs others before it)
    lines = re.findall(r"granclog: drawing figures: (\d+)/(\d+) figure", cap.err)
    assert lines and lines[-1][0] == lines[-1][1] and int(lines[-1][0]) >= 4   # 3 snapshots, fig4, laws, ...


def test_no_progress_by_default_or_when_quiet(tmp_path, capsys):
    sweep, loader = _sweep(tmp_path / "sweep")
    assert gp.plot_paths([sweep], tmp_path / "a", loader=loader)
    assert gp.plot_paths([sweep], tmp_path / "b", loader=loader, quiet=True)
    assert capsys.readouterr().err == ""


def test_progress_bars_on_a_terminal(tmp_path, monkeypatch):
    class Terminal(io.StringIO):
        def isatty(self):
            return True

    term = Terminal()
    monkeypatch.setattr(sys, "stderr", term)
    sweep, loader = _sweep(tmp_path / "sweep")
    gp.plot_paths([sweep], tmp_path / "figs", loader=loader, quiet=False)
    text = term.getvalue()
    assert re.search(r"loading run files: 100%.*2/2", text), text
    assert re.search(r"drawing figures: 100%", text), text


# ---------------------------------------------------------------- 2. reused folder

def test_reused_folder_holds_only_the_new_figures(tmp_path):
    """Plot data A, then data B into the same folder: no figure of A is left beside
    B's summary.json, and files that are not granclog's own stay untouched."""
    figdir = tmp_path / "figs"
    a, load_a = _sweep(tmp_path / "a", N=300, Lx=20.0, Rs=(1.0, 1.5), arches=True)
    first = gp.plot_paths([a], figdir, loader=load_a)
    assert any("N300_Lx20" in p.name for p in first)
    foreign = {"notes.txt": "mine", "fig4_outflow_N300_Lx20_edited.png": "mine",
               "my_fig4_outflow_N300_Lx20.png": "mine", "fig4_outflow_N300_Lx20.svg": "mine",
               "summary.json.bak": "mine", "fig1_snapshot.png": "mine", "laws.png": "mine"}
    for name, text in foreign.items():
        (figdir / name).write_text(text)
    (figdir / "old").mkdir()
    (figdir / "old" / "fig4_outflow_N300_Lx20.png").write_text("mine")
    b, load_b = _sweep(tmp_path / "b", N=400, Lx=25.0, Rs=(1.25, 2.0))
    second = gp.plot_paths([b], figdir, loader=load_b)
    assert {p.parent for p in second} == {figdir}
    left = {p.name for p in figdir.iterdir()}
    assert left == {p.name for p in second} | set(foreign) | {"old"}
    assert not any("N300" in p.name for p in second)
    assert not any(n.startswith("arches_") for n in left)      # B has no arch records
    for name, text in foreign.items():
        assert (figdir / name).read_text() == text
    assert (figdir / "old" / "fig4_outflow_N300_Lx20.png").read_text() == "mine"
    summ = json.loads((figdir / "summary.json").read_text())
    assert set(summ["groups"]) == {"N400_Lx25_R1.25", "N400_Lx25_R2"}
    assert gp.owned_files(figdir) == sorted(second)


def test_replotting_a_subset_removes_the_other_figures(tmp_path):
    """summary.json describes what was drawn last; so does the folder."""
    figdir = tmp_path / "figs"
    sweep, loader = _sweep(tmp_path / "sweep")
    gp.plot_paths([sweep], figdir, loader=loader)
    out = gp.plot_paths([sweep], figdir, loader=loader, only=["fig4"])
    assert {p.name for p in figdir.iterdir()} == {p.name for p in out} == {
        "fig4_outflow_N300_Lx20.png", "fig4_outflow_N300_Lx20.pdf", "summary.json"}


def test_failed_drawing_leaves_the_folder_as_it_was(tmp_path, monkeypatch):
    figdir = tmp_path / "figs"
    sweep, loader = _sweep(tmp_path / "sweep")
    gp.plot_paths([sweep], figdir, loader=loader)
    before = snapshot_dir(figdir)

    def broken(*a, **k):
        raise RuntimeError("a fit went wrong")

    monkeypatch.setattr(laws_module, "laws_figure", broken)
    with pytest.raises(RuntimeError, match="a fit went wrong"):
        gp.plot_paths([sweep], figdir, loader=loader)
    assert snapshot_dir(figdir) == before
    assert sorted(p.name for p in figdir.iterdir()) == sorted(before)   # no staging folder left


def test_nothing_to_draw_leaves_the_folder_as_it_was(tmp_path):
    figdir = tmp_path / "figs"
    sweep, loader = _sweep(tmp_path / "sweep")
    gp.plot_paths([sweep], figdir, loader=loader)
    before = snapshot_dir(figdir)
    assert gp.plot_paths([sweep], figdir, loader=loader, only=["arches"]) == []
    assert snapshot_dir(figdir) == before
    assert sorted(p.name for p in figdir.iterdir()) == sorted(before)
    # and a folder that did not exist is not created
    assert gp.plot_paths([sweep], tmp_path / "none", loader=loader, only=["arches"]) == []
    assert not (tmp_path / "none").exists()


def test_owned_files_are_only_granclog_names(tmp_path):
    for name in ("fig1_snapshot_N2000_Lx50_R1.5.png", "fig2_angles_N150_Lx20_R0.75.pdf",
                 "fig3_displacements_R0.7.png", "fig3_components_N300_Lx20_R0.7.pdf",
                 "fig4_outflow_N1000_Lx50.png", "fig4_outflow_N1000_Lx50_R2.pdf",
                 "laws_outflow_N1000_Lx50.png", "arches_stats.png", "arches_stats_Lx20.pdf",
                 "summary.json", "fig1_snapshot_N10_Lx1e+03_R-1.png",
                 # not granclog's (anymore, or ever)
                 "fig1_snapshot.png", "fig4_outflow.png", "laws.png", "arches.png",
                 "fig3_displacements.png", "fig4_outflow_N1000_Lx50.svg", "fig4_outflow_N1000_Lx50 (1).png",
                 "x_fig4_outflow_N1000_Lx50.png", "laws_outflow_N1000.png", "summary.json~", "notes.txt"):
        (tmp_path / name).write_text("")
    (tmp_path / "fig4_outflow_N1_Lx2.png").mkdir()      # a folder, not a file
    assert [p.name for p in gp.owned_files(tmp_path)] == sorted([
        "fig1_snapshot_N2000_Lx50_R1.5.png", "fig2_angles_N150_Lx20_R0.75.pdf",
        "fig3_displacements_R0.7.png", "fig3_components_N300_Lx20_R0.7.pdf",
        "fig4_outflow_N1000_Lx50.png", "fig4_outflow_N1000_Lx50_R2.pdf",
        "laws_outflow_N1000_Lx50.png", "arches_stats.png", "arches_stats_Lx20.pdf",
        "summary.json", "fig1_snapshot_N10_Lx1e+03_R-1.png"])
    assert gp.owned_files(tmp_path / "absent") == []


# ---------------------------------------------------------------- 3. empty folder

def test_folder_without_run_files_is_an_error(tmp_path):
    empty = tmp_path / "empty"
    (empty / "R=1").mkdir(parents=True)
    (empty / "R=1" / "seed=1.h5.lock").write_text("")
    (empty / "notes.txt").write_text("")
    with pytest.raises(FileFormatError) as exc:
        gp.plot_paths([empty], tmp_path / "figs")
    assert str(exc.value) == f"{empty}: a folder without run files (*.h5)"
    assert not (tmp_path / "figs").exists()
    # also beside data
    sweep, loader = _sweep(tmp_path / "sweep")
    with pytest.raises(FileFormatError, match="a folder without run files"):
        gp.plot_paths([sweep, empty], tmp_path / "figs", loader=loader)
    assert not (tmp_path / "figs").exists()


def test_cli_plot_of_an_empty_folder_exits_2_with_one_line(tmp_path, run_cli):
    (tmp_path / "empty").mkdir()
    code, out, err = run_cli(["plot", tmp_path / "empty", "-o", tmp_path / "figs"])
    assert code == 2 and out == ""
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert lines == [f"Error: {tmp_path / 'empty'}: a folder without run files (*.h5)"]
    assert not (tmp_path / "figs").exists()


# ---------------------------------------------------------------- 4. tradeoff ticks

def _tradeoff_rows(cost):
    """Rows as tradeoff.summarise makes them, with these costs (over the default's)."""
    from granclog.runner.tradeoff import OBSERVABLES

    rng = np.random.default_rng(0)
    rows = []
    settings = [(e, dl) for e in (1e-8, 1e-6, 1e-4) for dl in (0.4, 0.2, 0.1, 0.05, 0.025)]
    for (eps, delta), c in zip(settings, cost):
        r = {"epsilon": eps, "delta": delta, "eta": 0.0, "cost_ratio": c, "reference": (eps, delta) == (1e-8, 0.025)}
        for o in OBSERVABLES:
            v = rng.normal(0, 0.1)
            r.update({f"{o.name}_dev": v, f"{o.name}_dev_lo": v - 0.05, f"{o.name}_dev_hi": v + 0.05})
        rows.append(r)
    return rows


def _x_labels(fig, ax):
    """(text, window extent) of the x tick labels drawn inside the axes' width."""
    r = fig.canvas.get_renderer()
    box = ax.get_window_extent(r)
    out = []
    for t in ax.xaxis.get_ticklabels(which="both"):
        if not (t.get_visible() and t.get_text()):
            continue
        e = t.get_window_extent(r)
        if box.x0 - 1 <= (e.x0 + e.x1) / 2 <= box.x1 + 1:
            out.append((t.get_text(), e))
    return sorted(out, key=lambda te: te[1].x0)


@pytest.mark.parametrize("lo,hi", [(42, 58), (101, 104), (1.0, 1.3), (30, 200),
                                   (300, 2600), (8, 600), (0.3, 5000), (0.01, 1e5)])
def test_tradeoff_tick_labels_do_not_overlap(lo, hi):
    """From 3 % to seven decades of cost: a few plain labels, none overlapping,
    none in the scientific notation that crowded a narrow axis (4.4x10^1 ...)."""
    from granclog.runner.tradeoff import OBSERVABLES

    cost = np.geomspace(lo, hi, 15)[np.random.default_rng(1).permutation(15)]
    fig = tradeoff_figure(_tradeoff_rows(cost), OBSERVABLES, {"rho": 0.02})
    fig.canvas.draw()
    for ax in fig.axes:
        assert ax.get_xscale() == "log"
        labels = _x_labels(fig, ax)
        assert 2 <= len(labels) <= 7, [t for t, _ in labels]
        for (t1, e1), (t2, e2) in zip(labels, labels[1:]):
            assert e1.x1 + 2 <= e2.x0, f"{t1!r} and {t2!r} overlap on {ax.get_title()}"
        for t, _ in labels:
            assert re.fullmatch(r"[0-9.e+-]+", t), t
            v = float(t)
            assert ax.get_xlim()[0] <= v <= ax.get_xlim()[1]


def test_tradeoff_figure_is_still_written(tmp_path):
    from granclog.runner.tradeoff import OBSERVABLES

    png, pdf = gp.fig_tradeoff(_tradeoff_rows(np.linspace(0.4, 0.6, 15)), OBSERVABLES, {}, tmp_path / "t")
    assert png == tmp_path / "t" / "tradeoff.png" and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert pdf.suffix == ".pdf" and pdf.exists()


# ---------------------------------------------------------------- 5. hole width line

def _arch_groups(Rs, span_of, radius=None):
    runs = []
    for R in Rs:
        run = fake_run(N=200, Lx=20, R=R, n_aval=300, displacements=False, angles=False)
        if radius is not None:
            run.config["grains"]["radius"] = radius(R)
        rng = np.random.default_rng(int(R * 100))
        size = 2 + rng.poisson(2 * R, 300)
        run.observables["arch_size"] = size
        run.observables["arch_span"] = span_of(R) + rng.normal(0, 0.1, 300)
        runs.append(run)
    return gp.group_runs(runs)


@pytest.mark.parametrize("case", ["above", "below", "tight", "one_R", "two_radii"])
def test_hole_width_line_is_inside_the_span_panel(case):
    """The reference 2R lies inside the y range with a margin, is drawn across the
    panel (also for a single R), and the legend does not sit on it."""
    Rs, span, radius = {
        "above": ((0.75, 1.25, 2.0), lambda R: 2 * R + 1.5, None),
        "below": ((0.75, 1.25, 2.0, 3.0), lambda R: 2 * R - 1.0, None),   # 2R on top
        "tight": ((0.75, 1.0, 1.5, 2.0), lambda R: 2 * R + 0.1, None),
        "one_R": ((1.25,), lambda R: 2 * R + 0.5, None),
        "two_radii": ((0.75, 1.25, 2.0), lambda R: 2 * R - 0.5, lambda R: 0.7 if R < 1 else 0.6),
    }[case]
    fig = arches_figure(arches(_arch_groups(Rs, span, radius)))
    fig.canvas.draw()
    ax = fig.axes[2]
    (line,) = [ln for ln in ax.get_lines() if ln.get_label() == "hole width 2R"]
    x, y = (np.asarray(v, float) for v in line.get_data())
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    inside = (x >= x0) & (x <= x1)
    assert inside.sum() >= 1 and (inside.sum() >= 2 or line.get_marker() not in ("None", None, ""))
    margin = 0.03 * (y1 - y0)
    assert np.all(y[inside] >= y0 + margin) and np.all(y[inside] <= y1 - margin), (y, (y0, y1))
    assert line.get_linestyle() != "None" and line.get_visible() and line.get_alpha() in (None, 1)
    # the error bars of the spans are inside too
    for c in ax.containers:
        for seg in c.lines[2][0].get_segments() if c.lines[2] else []:
            assert y0 <= seg[:, 1].min() and seg[:, 1].max() <= y1
    # and the legend leaves most of the line visible
    leg = ax.get_legend().get_window_extent(fig.canvas.get_renderer())
    xs = np.linspace(max(x0, x[inside].min()), min(x1, x[inside].max()), 200)
    pts = ax.transData.transform(np.column_stack([xs, np.interp(xs, x[inside], y[inside])]))
    covered = np.mean([leg.contains(px, py) for px, py in pts])
    assert covered < 0.1, covered
