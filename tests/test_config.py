"""Config parsing and validation (granclog.config)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from granclog.config import Config, default_config_text, load_config, parse_config, parse_set
from granclog.errors import ConfigError


def test_default_toml_equals_dataclass_defaults():
    # the built-in scene and the defaults of an empty config must be one and the same
    assert parse_config(default_config_text()) == Config()
    assert parse_config("") == Config()
    cfg = load_config(None, physics=False)
    assert (cfg.grains.N, cfg.bin.Lx, cfg.hole.R, cfg.protocol.avalanches) == (2000, 50.0, 1.5, 3000)
    assert cfg.grains.radius == 1 / math.sqrt(2) or abs(cfg.grains.radius - 1 / math.sqrt(2)) < 1e-15


def test_default_scene_passes_engine_checks():
    load_config(None)  # physics=True: EngineParams.validate()


def test_round_trip_and_flat():
    cfg = parse_config("seed = 3\n[hole]\nR = [0.75, 1.5]\nedge = 'line'\n[bin]\nLx = 30\nLy = 200\n")
    assert parse_config(cfg.to_toml()) == cfg
    assert cfg.flat()["hole.R"] == [0.75, 1.5]
    assert cfg.bin.Lx == 30.0 and isinstance(cfg.bin.Lx, float)  # ints accepted for floats
    assert cfg.to_dict()["hole"]["edge"] == "line"


def test_expand_over_R():
    cfg = parse_config("[hole]\nR = [0.75, 1.0, 2.0]\n")
    assert cfg.is_sweep
    runs = cfg.expand()
    assert [c.hole.R for c in runs] == [0.75, 1.0, 2.0]
    assert all(not c.is_sweep and c.bin == cfg.bin for c in runs)
    with pytest.raises(ConfigError) as e:
        cfg.engine_params()
    assert e.value.key == "hole.R" and "sweep" in e.value.message
    assert runs[1].engine_params().R == 1.0


def test_set_overrides():
    cfg = parse_config("", ["hole.R=1.25", "hole.edge=line", "grains.N=300", "seed=9",
                            "measure.displacements=true", 'dynamics.schedule="sweep"'])
    assert (cfg.hole.R, cfg.hole.edge, cfg.grains.N, cfg.seed) == (1.25, "line", 300, 9)
    assert cfg.measure.displacements is True and cfg.dynamics.schedule == "sweep"
    assert parse_config("", ["hole.R=[1,2]"]).hole.R == (1.0, 2.0)
    assert parse_set("bin.Lx = 12.5") == ("bin.Lx", 12.5)


def test_with_values_validates():
    cfg = Config()
    assert cfg.with_values(**{"hole.R": 2.0}).hole.R == 2.0
    with pytest.raises(ConfigError) as e:
        cfg.with_values(**{"dynamics.delta": -1.0})
    assert e.value.key == "dynamics.delta"


def test_diff_names_keys_and_ignores_checkpoint_cadence():
    a = parse_config("")
    b = parse_config("", ["grains.N=1000", "output.checkpoint_every_s=1"])
    assert a.diff(b) == ["grains.N"]


BAD = [
    # (toml text, overrides, key)
    ("[bin]\nLx = -1\n", [], "bin.Lx"),
    ("[bin]\nLy = 0\n", [], "bin.Ly"),
    ("[bin]\nLx = nan\n", [], "bin.Lx"),
    ("[bin]\nLy = inf\n", [], "bin.Ly"),
    ("[grains]\nN = 0\n", [], "grains.N"),
    ("[grains]\nN = true\n", [], "grains.N"),  # bool is not int
    ("[grains]\nN = 10.0\n", [], "grains.N"),
    ("[grains]\nradius = 0\n", [], "grains.radius"),
    ("[grains]\nradius = 1e-4\n", [], "grains.radius"),  # too small for the cell grid
    ("[hole]\nR = 30\n", [], "hole.R"),
    ("[hole]\nR = -0.5\n", [], "hole.R"),
    ("[hole]\nR = []\n", [], "hole.R"),
    ("[hole]\nR = 'big'\n", [], "hole.R"),
    ("[hole]\nedge = 'round'\n", [], "hole.edge"),
    ("[dynamics]\ndelta = 0\n", [], "dynamics.delta"),
    ("[dynamics]\ndelta = 0.9\n", [], "dynamics.delta"),  # too large for the stencil
    ("[dynamics]\nepsilon = 0.5\n", [], "dynamics.epsilon"),
    ("[dynamics]\nschedule = 'lazy'\n", [], "dynamics.schedule"),
    ("[dynamics]\nmax_steps = 0\n", [], "dynamics.max_steps"),
    ("[protocol]\navalanches = -1\n", [], "protocol.avalanches"),
    ("[protocol]\nburnin_outflow = -3\n", [], "protocol.burnin_outflow"),
    ("[measure]\ncontact_angles = 1\n", [], "measure.contact_angles"),
    ("[measure]\nangle_bin_deg = 7\n", [], "measure.angle_bin_deg"),
    ("[output]\ncheckpoint_every_s = -1\n", [], "output.checkpoint_every_s"),
    ("[grains]\nN = 100000\n", [], "bin.Ly"),  # pile does not fit
    ("[bin]\nwidth = 3\n", [], "bin.width"),
    ("[nonsense]\nx = 1\n", [], "nonsense"),
    ("seed = -1\n", [], "seed"),
    ("bin = 3\n", [], "bin"),
    ("", ["grains.N=abc"], "grains.N"),
    ("", ["dynamics.max_steps=99999999999999999999"], "dynamics.max_steps"),
    ("", ["bin.Lx=" + "9" * 400], "bin.Lx"),
    ("", ["grains.M=3"], "grains.M"),
    ("", ["grains.N"], "grains.N"),
]


@pytest.mark.parametrize("text,overrides,key", BAD)
def test_bad_configs(text, overrides, key):
    with pytest.raises(ConfigError) as e:
        load_config_text(text, overrides)
    assert e.value.key == key, e.value
    assert "\n" not in str(e.value)


def load_config_text(text, overrides):
    cfg = parse_config(text, overrides)
    cfg.validate_physics()
    return cfg


def test_not_toml_and_missing_file(tmp_path):
    with pytest.raises(ConfigError) as e:
        parse_config("[bin\nLx=3", origin="x.toml")
    assert e.value.key == "x.toml" and "TOML" in e.value.message
    with pytest.raises(ConfigError) as e:
        load_config(tmp_path / "nope.toml")
    assert "not found" in e.value.message


def test_unknown_key_suggests():
    with pytest.raises(ConfigError) as e:
        parse_config("[grains]\nradus = 1\n")
    assert "grains.radius" in e.value.message


@settings(max_examples=40, deadline=None)
@given(
    Lx=st.floats(10, 200),
    N=st.integers(1, 500),
    R=st.one_of(st.floats(0, 4.9), st.lists(st.floats(0, 4.9), min_size=1, max_size=4, unique=True)),
    seed=st.integers(0, 2**63 - 1),
    delta=st.floats(1e-3, 0.2),
    eps=st.floats(1e-9, 0.07),
    edge=st.sampled_from(["corner", "line"]),
    ca=st.booleans(),
)
def test_round_trip_property(Lx, N, R, seed, delta, eps, edge, ca):
    ov = [f"bin.Lx={Lx!r}", f"grains.N={N}", f"hole.R={R!r}", f"seed={seed}", f"dynamics.delta={delta!r}",
          f"dynamics.epsilon={eps!r}", f"hole.edge={edge}", f"measure.contact_angles={str(ca).lower()}"]
    cfg = parse_config("", ov)
    again = parse_config(cfg.to_toml())
    assert again == cfg
    assert again.flat() == cfg.flat()


CONFIGS = __import__("pathlib").Path(__file__).resolve().parent.parent / "configs"


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("*.toml")), ids=lambda p: p.name)
def test_shipped_configs_load_and_have_a_quick_twin(path):
    """Every shipped config passes the engine checks; each paper-scale config has a
    quick variant of the same scene kind (same hole sizes, schedule and measurements)."""
    cfg = load_config(path)
    if path.stem.endswith("_quick"):
        return
    quick = load_config(path.with_name(path.stem + "_quick.toml"))
    assert quick.hole.R == cfg.hole.R
    assert quick.dynamics == cfg.dynamics
    assert quick.measure.arches == cfg.measure.arches
    assert quick.protocol.avalanches <= cfg.protocol.avalanches


def test_paper_scale_configs():
    """The issue's scales: Fig. 1 N=2000, Lx=50, R=1.5, 3000 avalanches; Fig. 3 N/Lx
    families at R=0.7 with burn-in 5N; Fig. 4 N=4000, Lx=50, Ly=200, five R, 2N, 5e5."""
    f1 = load_config(CONFIGS / "fig1.toml")
    assert (f1.grains.N, f1.bin.Lx, f1.hole.R, f1.protocol.avalanches) == (2000, 50.0, 1.5, 3000)
    for n, lx in [(300, 20.0), (625, 40.0), (2500, 80.0), (10000, 160.0)]:
        f3 = load_config(CONFIGS / f"fig3_N{n}.toml")
        assert (f3.grains.N, f3.bin.Lx, f3.hole.R) == (n, lx, 0.7)
        assert f3.protocol.burnin_avalanches + f3.protocol.burnin_outflow == 5 * n
    f4 = load_config(CONFIGS / "fig4.toml")
    assert (f4.grains.N, f4.bin.Lx, f4.bin.Ly) == (4000, 50.0, 200.0)
    assert list(f4.hole.R) == [0.75, 1.0, 1.25, 1.5, 2.0]
    assert (f4.protocol.burnin_outflow, f4.protocol.avalanches) == (8000, 500000)
