"""Config parsing and validation (granclog.config)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from granclog.config import (
    Config,
    default_config_text,
    dump_toml,
    load_config,
    parse_config,
    parse_set,
    shipped_config_text,
    shipped_configs,
    tomllib,
)
from granclog.errors import ConfigError


def test_default_toml_equals_dataclass_defaults():
    # the built-in scene and the defaults of an empty config must be one and the same
    assert parse_config(default_config_text()) == Config()
    assert parse_config("") == Config()
    cfg = load_config(None)
    assert (cfg.grains.N, cfg.bin.Lx, cfg.hole.R, cfg.protocol.avalanches) == (2000, 50.0, 1.5, 3000)
    assert cfg.grains.radius == 1 / math.sqrt(2) or abs(cfg.grains.radius - 1 / math.sqrt(2)) < 1e-15


def test_default_scene_passes_engine_checks():
    load_config(None).engine_params().validate()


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
    return parse_config(text, overrides)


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


#: the shipped configs: package data (the repository's top-level configs/ links to this folder)
CONFIGS = __import__("pathlib").Path(__file__).resolve().parent.parent / "granclog" / "configs"
PAPER = ["fig1", "fig2", "fig3_N300", "fig3_N625", "fig3_N2500", "fig3_N10000", "fig4", "fig4_wide", "fig4_fast", "arches"]
#: the shipped scenes beyond the paper's bin (fixed grains, docs/model.md)
SCENES = ["silo_rough", "silo_smooth", "silo_obstacle", "hopper"]


@pytest.mark.parametrize("path", sorted(p for p in CONFIGS.glob("*.toml") if p.stem != "default"),
                         ids=lambda p: p.name)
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


def test_shipped_configs_are_package_data_and_load_by_name(tmp_path, monkeypatch):
    """The paper's configs ship inside the package (so a wheel has them); a bare name
    that is not a file loads one; the repository's configs/ is the same folder."""
    names = shipped_configs()
    assert set(names) == {"default"} | set(PAPER + SCENES) | {n + "_quick" for n in PAPER + SCENES}
    assert names["fig2_quick"].startswith("Fig. 2, quick")
    monkeypatch.chdir(tmp_path)  # no file of that name here
    for name in ("fig2_quick", "fig2_quick.toml"):
        cfg = load_config(name)
        assert cfg == load_config(CONFIGS / "fig2_quick.toml")
        assert cfg.source_toml == (CONFIGS / "fig2_quick.toml").read_text()
    assert load_config("default") == load_config(None)
    assert shipped_config_text("fig4") == (CONFIGS / "fig4.toml").read_text()
    # a folder of that name does not hide the shipped config; a file of that name wins
    (tmp_path / "fig4").mkdir()
    assert load_config("fig4") == load_config(CONFIGS / "fig4.toml")
    (tmp_path / "fig2_quick").write_text("seed = 99\n")
    assert load_config("fig2_quick").seed == 99
    # an unknown bare name says where the names are listed
    with pytest.raises(ConfigError) as e:
        load_config("fig9_quick")
    assert e.value.key == "fig9_quick" and "granclog configs" in e.value.message
    assert "fig2_quick" in e.value.message
    repo_configs = CONFIGS.parent.parent / "configs"
    assert sorted(p.name for p in repo_configs.glob("*.toml")) == sorted(p.name for p in CONFIGS.glob("*.toml"))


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


# ----------------------------------------------------------------------------- edge cases


def test_huge_bin_blames_the_bin_and_prints_a_readable_count():
    """bin.Ly = 1e308 is the key to blame (not grains.radius), and the cell count is short."""
    import re

    with pytest.raises(ConfigError) as e:
        parse_config("[bin]\nLx = 20.0\nLy = 40.0\n[grains]\nN = 150\n", ["bin.Ly=1e308"])
    assert e.value.key == "bin.Ly", e.value
    assert "e+30" in e.value.message and "cells" in e.value.message
    assert not re.search(r"\d{12}", str(e.value)), e.value  # no 300-digit number
    assert len(str(e.value)) < 200
    with pytest.raises(ConfigError) as e:
        parse_config("", ["bin.Lx=1e300", "bin.Ly=1e300"])
    assert e.value.key == "bin.Lx" and not re.search(r"\d{12}", str(e.value))
    with pytest.raises(ConfigError) as e:  # a tiny grain still blames the radius, counted exactly
        parse_config("", ["grains.radius=0.0001"])
    assert e.value.key == "grains.radius" and "cells exceed 50,000,000" in e.value.message
    parse_config("", ["bin.Ly=2e4"])  # a tall bin with a grid that fits is fine


def test_huge_bin_counts_cells_past_the_float_range():
    """2 (Lx/d)(Ly/d) overflows for Ly = 1e308: the count comes from logarithms, not "inf"."""
    with pytest.raises(ConfigError) as e:
        parse_config("", ["bin.Ly=1e308"])
    d = 2 * math.sqrt(0.5) - 1e-6
    log10 = math.log10(2.0) + math.log10(50.0 / d) + math.log10(1e308 / d)
    assert "inf" not in e.value.message
    assert f"about {10 ** (log10 - 309):.2g}e+309 cells" in e.value.message, e.value


@pytest.mark.parametrize("Lx", [2.0, 3.0, 3.9])
def test_a_bin_too_narrow_for_any_delta_blames_the_bin_and_names_its_narrowest(Lx):
    """No delta > 0 fits the stencil of these bins: the error names bin.Lx and the narrowest
    width that takes the config's delta (which passes), not a (negative) bound on delta."""
    sets = [f"bin.Lx={Lx}", "hole.R=0.9", "grains.N=10"]
    with pytest.raises(ConfigError) as e:
        parse_config("", sets)
    assert e.value.key == "bin.Lx", e.value
    narrowest = e.value.message.split("is ")[-1].split(" wide")[0]
    assert "delta = 0.1" in e.value.message and "-" not in e.value.message
    parse_config("", sets[1:] + [f"bin.Lx={narrowest}"])            # the width named passes
    exact = parse_config("", sets[1:] + [f"bin.Lx={narrowest}"]).engine_params().narrowest_Lx()
    assert float(narrowest) - exact < 1e-5 * exact
    with pytest.raises(ConfigError) as e:                              # one float below it does not
        parse_config("", sets[1:] + [f"bin.Lx={math.nextafter(exact, 0.0)!r}"])
    assert e.value.key == "bin.Lx"


def test_a_delta_too_large_for_its_bin_names_the_bound_and_a_bin_that_takes_it():
    sets = ["bin.Lx=4.0", "hole.R=0.9", "grains.N=10", "dynamics.delta=0.3"]
    with pytest.raises(ConfigError) as e:
        parse_config("", sets)
    assert e.value.key == "dynamics.delta", e.value
    bound = float(e.value.message.split("must be < ")[1].split(";")[0])
    wider = e.value.message.split("a bin ")[-1].split(" wide")[0]
    assert 0 < bound < 0.3 and 4.0 < float(wider) < 5.0
    parse_config("", sets[:3] + [f"dynamics.delta={bound * 0.999}"])
    parse_config("", sets[1:] + [f"bin.Lx={wider}"])
    with pytest.raises(ConfigError) as e:                              # no bin takes this delta
        parse_config("", ["dynamics.delta=0.9"])
    assert e.value.key == "dynamics.delta" and "of any bin" in e.value.message, e.value


def test_utf8_bom_is_accepted(tmp_path):
    """A config saved with a UTF-8 byte-order mark (some Windows editors) reads as without."""
    text = "seed = 5\n[hole]\nR = 1.25\n"
    p = tmp_path / "bom.toml"
    p.write_text(text, encoding="utf-8-sig")
    assert p.read_bytes().startswith(b"\xef\xbb\xbf")
    assert load_config(p) == parse_config(text)
    assert load_config(p).source_toml == text
    assert parse_config("\ufeff" + text) == parse_config(text)


def test_toml_writer_escapes_what_toml_requires():
    """The writer (tomli-w) escapes newlines, quotes, backslashes and control characters,
    which the old hand-written one emitted raw (invalid TOML)."""
    data = {"seed": 3, "s": "two\nlines", "q": 'a "quoted" \\ back\tslash \x01\x7f',
            "t": {"u": "caf\u00e9 \u2603", "R": [0.75, 1.0], "big": 2**63 - 1, "f": 0.1 + 0.2,
                  "b": True}}
    text = dump_toml(data)
    assert tomllib.loads(text) == data
    cfg = parse_config("seed = 3\n[hole]\nR = [0.75, 1.5]\nedge = 'line'\n")
    assert tomllib.loads(cfg.to_toml()) == cfg.to_dict()
    assert parse_config(cfg.to_toml()) == cfg


@pytest.mark.parametrize("edge,R,blocked", [
    ("corner", 0.0, True), ("corner", 0.5, True), ("corner", 0.7, True),
    ("corner", 0.7071067811865476, False),  # R = r: a grain fits with zero clearance (docs/model.md)
    ("corner", 1.5, False), ("line", 0.0, True), ("line", 0.1, False), ("line", 0.5, False),
])
def test_hole_warning_only_where_no_grain_can_pass(edge, R, blocked):
    cfg = parse_config("", [f"hole.edge={edge}", f"hole.R={R!r}"])
    w = cfg.hole_warning()
    assert (w is not None) == blocked
    if blocked:
        assert "\n" not in w and "no grain can pass" in w and "rho = 1" in w and f"{R:g}" in w
        assert ("grains.radius = 0.707" in w) == (edge == "corner")


def test_hole_warning_of_a_sweep_is_one_line():
    cfg = parse_config("", ["hole.R=[0.25, 0.5, 1.0, 1.5]"])
    assert cfg.blocked_R() == (0.25, 0.5)
    w = cfg.hole_warning()
    assert w.count("\n") == 0 and "0.25, 0.5 <" in w and "1.5" not in w


def test_one_schema_makes_the_dataclasses_the_default_scene_and_the_key_list():
    from granclog.config import SCHEMA, PARAM_KEYS, describe_keys
    from granclog.engine import EngineParams, MeasureSpec

    data = tomllib.loads(default_config_text())
    def dotted(prefix, table):   # sub-tables ([scene.obstacle]) opened
        for k, v in table.items():
            yield from dotted(f"{prefix}.{k}", v) if isinstance(v, dict) else [f"{prefix}.{k}"]

    in_default = {"seed"} | {k for s, t in data.items() if isinstance(t, dict) for k in dotted(s, t)}
    assert in_default == {k.dotted for k in SCHEMA}          # the built-in scene writes every key
    assert Config().flat() == {k.dotted: k.toml_default for k in SCHEMA}   # TOML values
    listing = describe_keys().splitlines()
    assert [ln.split()[0] for ln in listing] == [k.dotted for k in SCHEMA]
    assert all(k.doc for k in SCHEMA)
    # every engine parameter is fed by exactly one key, with the engine's own default
    fed = {k.param for k in SCHEMA if k.param}
    assert fed == set(EngineParams.__dataclass_fields__) | set(MeasureSpec.__dataclass_fields__)
    assert PARAM_KEYS["Ly"] == "bin.Ly" and Config().bin.Ly == EngineParams().Ly


def test_engine_limits_are_reported_under_the_config_key():
    # the engine names its parameter; the config names the key that feeds it
    with pytest.raises(ConfigError) as e:
        parse_config("[dynamics]\ndelta = 0.6\n")
    assert e.value.key == "dynamics.delta" and "stencil" in e.value.message
    with pytest.raises(ConfigError) as e:
        parse_config("[dynamics]\nepsilon = 1e-13\n")
    assert e.value.key == "dynamics.epsilon"


def test_eta_key_default_and_limits():
    # the default, 0, derives eta from epsilon exactly as before the key existed
    cfg = Config()
    assert cfg.dynamics.eta == 0.0 and "dynamics.eta" in cfg.flat()
    assert cfg.engine_params().shortest_move() == max(1e-3 * cfg.dynamics.epsilon, 1e-12)
    given_eta = parse_config("[dynamics]\nepsilon = 1e-6\neta = 1e-7\n")
    assert given_eta.engine_params().shortest_move() == 1e-7
    assert parse_config(given_eta.to_toml()) == given_eta
    # a stored config written before the key existed reads as the derived default
    assert parse_config("[dynamics]\ndelta = 0.1\n").dynamics.eta == 0.0
    for bad in ("1e-5", "1e-13", "-1e-7"):     # above epsilon, below 1e-12, negative
        with pytest.raises(ConfigError) as e:
            parse_config(f"[dynamics]\nepsilon = 1e-6\neta = {bad}\n")
        assert e.value.key == "dynamics.eta" and "epsilon" in e.value.message
    with pytest.raises(ConfigError) as e:      # eta = epsilon is allowed, then epsilon falls below it
        parse_config("[dynamics]\neta = 1e-6\n", ["dynamics.epsilon=1e-8"])
    assert e.value.key == "dynamics.eta"
