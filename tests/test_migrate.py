"""Run files of an older schema go on: resumed to the records of an uninterrupted run,
rewritten in this schema by their first checkpoint (granclog.store.migrate)."""

from __future__ import annotations

import h5py
import numpy as np

from granclog.config import parse_config
from granclog.runner.experiment import run_experiment
from granclog.runner.resume import is_complete
from granclog.store import SCHEMA_VERSION, load_run
from tests.conftest import SMALL_TOML, assert_same_run
from tests.test_store import write_schema2


def test_schema2_file_resumes_exactly_and_is_rewritten(tmp_path, capsys):
    """A run of schema 2 (positions and moved_since twice in the state) stopped in the
    measurement goes on bit for bit; its first checkpoint drops the copy."""
    cfg = parse_config(SMALL_TOML)
    ref = tmp_path / "ref.h5"
    assert run_experiment(cfg, ref)["status"] == "done"
    now = tmp_path / "now.h5"
    assert run_experiment(cfg, now, stop_after=23)["status"] == "stopped"   # 17 measured
    old = write_schema2(now, tmp_path / "old.h5")
    capsys.readouterr()
    assert run_experiment(cfg, old, stop_after=1)["status"] == "stopped"
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"warning: {old}: a run file of schema 2, read as schema 3")
    d = load_run(old)
    assert d.schema_version == SCHEMA_VERSION == 3 and d.migrated == "" and d.n_measured == 18
    with h5py.File(old, "r") as f:
        assert f["granclog"].attrs["schema_version"] == 3
        assert "positions" not in f["granclog/state"] and "moved_since" not in f["granclog/state"]
        assert f["granclog/provenance"].attrs["since_avalanche"] == 0   # the same versions wrote it
    assert run_experiment(cfg, old)["status"] == "done"
    assert capsys.readouterr().err == ""  # no more migration
    a, b = load_run(old), load_run(ref)
    assert_same_run(a, b)
    for attr in ("observable_times", "burnin_steps", "burnin_times", "snapshot_times"):
        np.testing.assert_array_equal(getattr(a, attr), getattr(b, attr), err_msg=attr)
    for k in b.engine_state:
        np.testing.assert_array_equal(a.engine_state[k], b.engine_state[k], err_msg=k)
    np.testing.assert_array_equal(a.events["redeposited"], b.events["redeposited"])
    assert is_complete(old, cfg)
