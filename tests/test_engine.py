"""The engine: invariants after every avalanche, rho at small holes, the
exactness of the active scheduler, exact resume from the state, and the work
tally and what a truncated avalanche reports."""
import math
import re
import warnings
from dataclasses import replace

import numpy as np
import pytest

from granclog.engine import Engine, EngineParams, MeasureSpec, Trace
from granclog.errors import EngineError, ParamError
from tests import reference as ref


def make(N=500, Lx=25.0, Ly=80.0, R=1.25, edge="corner", schedule="active", seed=3, **kw):
    p = EngineParams(Lx=Lx, Ly=Ly, N=N, R=R, edge=edge, schedule=schedule, **kw)
    e = Engine(p, seed, MeasureSpec(displacements=True))
    e.deposit(N)
    return e


@pytest.mark.parametrize("edge", ["corner", "line"])
def test_invariants_after_every_avalanche(edge):
    e = make(edge=edge, R=1.5)
    ref.check_invariants(e)          # the BDRM deposit
    e.open_hole()
    ref.check_invariants(e)
    e.begin_measurement()
    rhos = []
    for k in range(2000):
        rec = e.avalanche()
        assert not rec.truncated
        rhos.append(rec.rho)
        # full brute-force rest check every 250 avalanches, cheap checks always
        ref.check_invariants(e, at_rest=(k % 500 == 499))
    assert max(rhos) > 1
    h = e.histograms()
    assert h["disp_s"].sum() > 0 and h["disp_zero"][0] > 0


def test_small_hole_corner_rho_is_one_and_large_hole_flows():
    e = make(R=0.7)
    e.open_hole()
    assert all(e.avalanche().rho == 1 for _ in range(300))
    e2 = make(R=2.0)
    e2.open_hole()
    assert max(e2.avalanche().rho for _ in range(100)) > 1


def run_records(N, Lx, R, edge, schedule, nav):
    e = make(N=N, Lx=Lx, Ly=4 * N / Lx + 10, R=R, edge=edge, schedule=schedule, seed=11)
    recs = [e.open_hole()] + [e.avalanche() for _ in range(nav)]
    return e, recs


@pytest.mark.parametrize("N,Lx", [(500, 25.0), pytest.param(2000, 50.0, marks=pytest.mark.validate)])
@pytest.mark.parametrize("edge", ["corner", "line"])
@pytest.mark.parametrize("R", [0.7, 2.0])
def test_active_scheduler_equals_full_sweep(N, Lx, R, edge):
    a, ra = run_records(N, Lx, R, edge, "active", 300)
    s, rs = run_records(N, Lx, R, edge, "sweep", 300)
    assert ra == rs
    assert np.array_equal(a.positions, s.positions)
    assert a.counters["step"] == s.counters["step"]
    assert a.counters["visits"] < s.counters["visits"]


@pytest.mark.parametrize("delta,eps", [("max", 1e-6), (0.1, 1e-3), (0.02, 1e-12)],
                         ids=["largest-delta", "large-eps", "small-delta-smallest-eps"])
def test_active_equals_sweep_at_the_extremes(delta, eps):
    """A move wakes only the grains within 2r + 2 eps + eta
    (kparams.WAKE, params.wake_of), not the whole reach 2r + delta + eps: exact at the
    widest shell (largest delta), the widest contact band (largest eps), and
    at the smallest eps, where eta = eps = 1e-12."""
    def run(schedule):
        p = EngineParams(Lx=20.0, Ly=60.0, N=300, R=1.5, epsilon=eps, schedule=schedule)
        p = replace(p, delta=p.max_delta() if delta == "max" else delta)
        e = Engine(p, 7)
        e.deposit(p.N)
        return e, [e.open_hole()] + [e.avalanche() for _ in range(60)]
    a, ra = run("active")
    s, rs = run("sweep")
    assert ra == rs and sum(r.moves for r in ra) > 10_000
    assert np.array_equal(a.positions, s.positions)


def test_resume_from_state_is_exact():
    e = make(R=1.5)
    e.open_hole()
    e.begin_measurement()
    for _ in range(50):
        e.avalanche()
    st = e.state_dict()
    tail = [e.avalanche() for _ in range(100)]
    e2 = Engine.from_state(e.params, e.seed, e.measure, st)
    tail2 = [e2.avalanche() for _ in range(100)]
    assert tail == tail2
    assert np.array_equal(e.positions, e2.positions)
    for k, v in e.histograms().items():
        assert np.array_equal(v, e2.histograms()[k]), k


def test_truncated_avalanche_is_flagged_and_resumes_exactly():
    # a hole a quarter of the bin wide never clogs: the avalanche is cut
    e = make(N=200, Lx=20.0, Ly=40.0, R=5.0, max_steps=200)
    with pytest.warns(RuntimeWarning, match="max_steps"):
        rec = e.open_hole()
    assert rec.truncated == 1 and rec.duration == 200
    st = e.state_dict()
    assert len(st["candidates"]) > 0
    with pytest.warns(RuntimeWarning):
        r1 = e.avalanche()
    e2 = Engine.from_state(e.params, e.seed, e.measure, st)
    with pytest.warns(RuntimeWarning):
        r2 = e2.avalanche()
    assert r1 == r2 and np.array_equal(e.positions, e2.positions)
    ref.check_invariants(e, at_rest=False)


def test_deposit_is_at_rest_and_dense():
    e = make(N=500, R=0.0)
    ref.check_invariants(e)
    from granclog.engine.configuration import packing_fraction
    phi = packing_fraction(e.positions, e.params.Lx, e.params.radius)
    assert 0.7 < phi < 0.9069


def test_feet_are_nearest_floor_grains_beside_the_hole():
    e = make(R=1.25)
    e.open_hole()
    left, right = e.feet()
    pos = e.positions
    r, xc = e.params.radius, e.params.Lx / 2
    assert pos[left, 0] <= xc < pos[right, 0]
    sc = ref.Scene(e.params.Lx, r, e.params.R, "corner", e.params.epsilon)

    def rests(i, side):
        x, y = pos[i]
        on_floor = y - r <= sc.eps and sc.floor_under(x)
        ex = dict(sc.edges())[side]
        return on_floor or math.hypot(x - ex, y) <= r + sc.eps
    lefts = [i for i in range(len(pos)) if pos[i, 0] <= xc and rests(i, 0)]
    rights = [i for i in range(len(pos)) if pos[i, 0] > xc and rests(i, 1)]
    assert left == max(lefts, key=lambda i: pos[i, 0])
    assert right == min(rights, key=lambda i: pos[i, 0])


def test_rejects_bad_parameters():
    # the engine names its own parameters, never a config key
    for params, name in ((EngineParams(delta=0.6), "delta"), (EngineParams(R=25.0), "R"),
                         (EngineParams(N=100000, Ly=200), "Ly")):
        with pytest.raises(ParamError) as e:
            params.validate()
        assert e.value.param == name and "." not in str(e.value).split(":")[0]
    with pytest.raises(EngineError):
        Engine(EngineParams(N=10, Lx=20, Ly=40), 1).avalanche()


def traced_move_lengths(trace, before, Lx):
    """The time step index and length of every MOVE of a traced avalanche, recomputed
    in Python from the centres: each grain's previous centre is its last MOVE or
    REDEPOSIT, or its centre ``before`` the avalanche."""
    at = before.copy()
    steps, lengths = [], []
    for step, g, kind, xy in zip(trace.step, trace.grain, trace.kind, trace.xy):
        if kind == Trace.MOVE:
            dx = xy[0] - at[g, 0]
            if dx > 0.5 * Lx:
                dx -= Lx
            elif dx < -0.5 * Lx:
                dx += Lx
            dy = xy[1] - at[g, 1]
            steps.append(int(step))
            lengths.append(math.sqrt(dx * dx + dy * dy))
        if kind != Trace.LEAVE:
            at[g] = xy
    return np.array(steps, dtype=np.int64), np.array(lengths)


def tally_change(t0, t1):
    return ({k: t1["visits"][k] - t0["visits"][k] for k in t1["visits"]},
            np.subtract(t1["moves_by_length"], t0["moves_by_length"]))


def test_move_length_bins_are_closed_below():
    from granclog.engine.tally import MOVE_LENGTH_EDGES, length_bin
    for b, edge in enumerate(MOVE_LENGTH_EDGES):
        assert length_bin(edge) == b + 1 and length_bin(np.nextafter(edge, 0.0)) == b
    assert length_bin(0.0) == 0 and length_bin(0.1) == len(MOVE_LENGTH_EDGES)


def test_tally_sums_to_the_counters_and_is_no_part_of_the_state():
    e = make(R=1.5)
    e.open_hole()
    for _ in range(30):
        e.avalanche()
    t, c = e.tally(), e.counters
    v = t["visits"]
    assert set(v) == {"rest", "blocked", "fall", "roll", "leave"}
    assert sum(v.values()) == c["visits"] > 0
    assert v["fall"] + v["roll"] + v["leave"] == c["moves"]
    assert sum(t["moves_by_length"]) == v["fall"] + v["roll"] > 0
    assert v["leave"] > 0 and v["blocked"] > 0
    assert len(t["moves_by_length"]) == len(t["length_edges"]) + 1 == 5
    st = e.state_dict()
    assert not any("tally" in k for k in st)
    e2 = Engine.from_state(e.params, e.seed, e.measure, st)
    assert sum(e2.tally()["visits"].values()) == 0 == sum(e2.tally()["moves_by_length"])
    e.reset_tally()
    assert sum(e.tally()["visits"].values()) == 0
    e.avalanche()
    e2.avalanche()
    assert e.tally() == e2.tally()
    assert sum(e.tally()["visits"].values()) == e.counters["visits"] - c["visits"]


def test_tally_length_bins_match_a_recount_from_the_trace():
    e = make(R=1.5)
    e.open_hole()
    twin = Engine.from_state(e.params, e.seed, e.measure, e.state_dict())
    recount = np.zeros(5, dtype=np.int64)
    t0 = e.tally()
    n_moves = 0
    for _ in range(40):
        before = e.positions.copy()
        trace = Trace(capacity=16)          # small: reruns on a full buffer count nothing twice
        e.avalanche(trace)
        _, lengths = traced_move_lengths(trace, before, e.params.Lx)
        recount += np.bincount(np.digitize(lengths, t0["length_edges"]), minlength=5)
        n_moves += len(lengths)
        twin.avalanche()
    visits, by_length = tally_change(t0, e.tally())
    assert by_length.tolist() == recount.tolist()
    assert visits["fall"] + visits["roll"] == n_moves
    assert np.count_nonzero(recount) >= 3           # creeping moves as well as full steps
    # tracing changes nothing, the tally neither
    untraced = twin.tally()
    assert visits == untraced["visits"] and by_length.tolist() == untraced["moves_by_length"]


def test_truncated_avalanche_says_why_in_its_warning():
    # a hole a quarter of the bin wide never clogs: the avalanches are cut
    e = make(N=200, Lx=20.0, Ly=40.0, R=5.0, max_steps=25)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        e.open_hole()
    before = e.positions.copy()
    trace = Trace()
    with pytest.warns(RuntimeWarning, match="max_steps = 25: its last time step made") as w:
        rec = e.avalanche(trace)
    assert rec.truncated == 1 and rec.duration == 25
    m = re.search(r"made (\d+) moves, the longest fall or roll (\S+); (\d+) grains left",
                  str(w[0].message))
    assert m, str(w[0].message)
    steps, lengths = traced_move_lengths(trace, before, e.params.Lx)
    last = trace.step == 25
    exits = np.count_nonzero(last & (trace.kind == Trace.LEAVE) & np.isfinite(trace.xy[:, 0]))
    assert int(m.group(1)) == np.count_nonzero(steps == 25) + exits > 0
    assert m.group(2) == f"{lengths[steps == 25].max():.3g}"
    assert int(m.group(3)) == rec.rho
