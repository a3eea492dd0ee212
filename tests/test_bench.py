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
