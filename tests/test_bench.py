"""scripts/bench.py's side-by-side harness (no timing is asserted): both
schedulers run on the same state, alternating, and agree bit for bit."""
import importlib.util

from tests.conftest import REPO


def load_bench():
    spec = importlib.util.spec_from_file_location("bench", REPO / "scripts" / "bench.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_measure_pair_alternates_and_checks_identity():
    bench = load_bench()
    e, dep_rate = bench.steady_engine(300, 20.0, 40.0, 1.25, burnin=5)
    assert dep_rate > 0
    sw, act, ratios, same = bench.measure_pair(e, 3, rounds=2)
    assert same
    assert len(ratios) == 2 and all(r > 0 for r in ratios)
    # same work, fewer grain checks: the only difference is the schedule
    assert sw["moves_per_av"] == act["moves_per_av"] > 0
    assert act["checks_per_move"] < sw["checks_per_move"]


def test_breakdown_classes_cover_the_snapshot_visits():
    bench = load_bench()
    e, _ = bench.steady_engine(300, 20.0, 40.0, 1.25, burnin=5)
    before = e.state_dict()["positions"].copy()
    b = bench.breakdown(e, n_snap=4)
    assert b["visits"] > 0 and b["neighbours_per_visit"] > 0
    assert abs(sum(c["fraction"] for c in b["classes"].values()) - 1.0) < 1e-12
    # a snapshot of a running avalanche holds grains that move and grains that do not
    assert {"fall", "roll"} & set(b["classes"]) and {"rest", "blocked"} & set(b["classes"])
    assert b["gather_ns"] > 0 and b["update_ns"] > 0
    # the engine it was given is left as it was
    assert (e.state_dict()["positions"] == before).all()
