"""The arch over the hole among fixed grains (docs/model.md, "Fixed grains"): its bases are
the candidate feet (a mobile grain on the floor, at a hole edge or resting on a fixed
grain), its links are contacts of mobile grains only, and its window reaches the bases on
a hopper's rows; in the paper's bin the search is the one before, bit for bit."""
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from granclog.engine import Engine, EngineParams, MeasureSpec
from granclog.engine import arch
from granclog.engine.arch import WINDOW_DIAMETERS, arch_stats, find_arch
from granclog.engine.params import eta_of
from granclog.engine.space_np import first_overlap, min_image
from tests import reference as ref

R0 = 1.0 / math.sqrt(2.0)
D0 = 2.0 * R0
EPS = 1e-6
ETA = eta_of(EPS)

#: small scenes of each kind of fixed grains (as tests/test_fixed.py)
HOPPER = dict(Lx=16.0, Ly=50.0, N=120, R=1.2, hopper_angle_deg=50.0)
STEEP = dict(Lx=16.0, Ly=50.0, N=120, R=1.0, hopper_angle_deg=70.0)
OBSTACLE = dict(Lx=16.0, Ly=50.0, N=120, R=1.5, obstacle_height=4.0, obstacle_diameter=4.0)
ROUGH = dict(Lx=16.0, Ly=50.0, N=120, R=1.5, walls="rough")
#: and between smooth walls (docs/model.md, "Smooth walls"): alone and with the hopper
SMOOTH = dict(Lx=16.0, Ly=50.0, N=120, R=1.5, walls="smooth")
KINDS = {"hopper": HOPPER, "steep": STEEP, "obstacle": OBSTACLE, "rough": ROUGH, "smooth": SMOOTH,
         "smooth-hopper": dict(HOPPER, walls="smooth")}


def params(**kw):
    return EngineParams(radius=R0, epsilon=EPS, **kw)


def _no_overlap(mobile, fixed, Lx):
    both = np.vstack([mobile, fixed])
    assert first_overlap(both, Lx, D0 - EPS) is None


# ---------------------------------------------------------------- twins


def _find_arch_before(pos, Lx, r, R, eps, edge="corner"):
    """find_arch as it was before fixed grains (granclog 600103e), verbatim but for the
    module prefix: the paper's bin must give exactly this."""
    d = 2.0 * r
    rel = min_image(pos[:, 0] - 0.5 * Lx, Lx)
    win = np.flatnonzero((np.abs(rel) <= R + WINDOW_DIAMETERS * d) & (pos[:, 1] <= WINDOW_DIAMETERS * d))
    if win.size == 0:
        return None
    x = rel[win]
    y = pos[win, 1]
    left, right = arch._bases(pos[win, 0], y, x, Lx, r, R, eps, edge)
    if not left.any() or not right.any():
        return None
    pi, pj = arch._contacts(x, y, d + eps)
    limit = arch._height_limit(pi, pj, y, left, right)
    if limit is None:
        return None
    return win[arch._fewest_grain_chain(pi, pj, y <= limit, left, right)]


def _arch_stats_before(pos, Lx, r, R, eps, edge="corner"):
    chain = _find_arch_before(pos, Lx, r, R, eps, edge)
    if chain is None:
        return 0, float("nan")
    if len(chain) == 1:
        return 1, 0.0
    ends = min_image(pos[[chain[0], chain[-1]], 0] - 0.5 * Lx, Lx)
    return len(chain), abs(float(ends[1] - ends[0]))


def _dense_arch(pos, fixed, Lx, r, R, eps, eta, edge="corner"):
    """The arch by brute force, written from docs/model.md: all-pairs distances, a
    bisection over the heights and a breadth-first search (neighbours in index order).
    Bases: floor, edge, or a fixed grain within 2r + eps more than eta below (all fixed
    grains, minimum image); the window's top 12 diameters above the highest fixed grain's
    top within the window's x range."""
    xc, d = 0.5 * Lx, 2.0 * r
    rel = (pos[:, 0] - xc + 0.5 * Lx) % Lx - 0.5 * Lx
    frel = (fixed[:, 0] - xc + 0.5 * Lx) % Lx - 0.5 * Lx
    reach_x = R + WINDOW_DIAMETERS * d
    inside = np.abs(frel) <= reach_x
    top = WINDOW_DIAMETERS * d + (fixed[inside, 1].max() + r if inside.any() else 0.0)
    win = np.flatnonzero((np.abs(rel) <= reach_x) & (pos[:, 1] <= top))
    if not win.size:
        return None
    x, y = rel[win], pos[win, 1]
    on_floor = (y - r <= eps) & ((edge != "corner") | (np.abs(x) >= R))
    if edge == "corner" and R > 0:
        touch_l = np.hypot(x + R, y) <= r + eps
        touch_r = np.hypot(x - R, y) <= r + eps
    else:
        touch_l = touch_r = np.zeros(win.size, bool)
    fdx = (fixed[None, :, 0] - pos[win, 0][:, None] + 0.5 * Lx) % Lx - 0.5 * Lx
    fdy = fixed[None, :, 1] - y[:, None]
    held = ((np.hypot(fdx, fdy) <= d + eps) & (fdy < -eta)).any(axis=1)
    left = ((on_floor | held) & (x <= 0)) | touch_l
    right = ((on_floor | held) & (x > 0)) | touch_r
    if not left.any() or not right.any():
        return None
    path = ref.lowest_chain(x, y, left, right, d + eps)
    return None if path is None else win[np.array(path)]


# ---------------------------------------------------------------- hand-built arches


def _hopper_arch(angle, k, m, tilt=0.0, Lx=24.0, Ly=60.0):
    """A hopper scene and a flat arch in it: ``m + 1`` touching grains in a row, their ends
    resting on grain ``k`` of each hopper row (at ``90 - angle + tilt`` degrees from its
    centre); the hole's R is what makes the row fit. Returns (params, mobile, fixed)."""
    t, phi = math.radians(angle), math.radians(90.0 - angle + tilt)
    R = R0 * m - R0 - 2 * R0 * k * math.cos(t) + 2 * R0 * math.cos(phi)
    p = params(Lx=Lx, Ly=Ly, N=m + 1, R=R, hopper_angle_deg=angle)
    fixed = p.fixed_grains()
    g = fixed[k]                                   # the left row comes first, lowest grain first
    x0, y0 = g[0] + 2 * R0 * math.cos(phi), g[1] + 2 * R0 * math.sin(phi)
    mobile = np.array([(x0 + D0 * j, y0) for j in range(m + 1)])
    return p, mobile, fixed


def _check_hopper_arch(p, mobile, fixed, order):
    pos = mobile[order]
    chain = find_arch(pos, p.Lx, R0, p.R, EPS, fixed=fixed)
    assert chain is not None
    assert order[chain].tolist() == list(range(len(mobile)))
    size, span = arch_stats(pos, p.Lx, R0, p.R, EPS, fixed=fixed)
    assert size == len(mobile)
    assert span == pytest.approx(D0 * (len(mobile) - 1), rel=1e-12)
    assert _dense_arch(pos, fixed, p.Lx, R0, p.R, EPS, ETA).tolist() == chain.tolist()
    # the search before fixed grains sees no base on the rows: no arch
    assert find_arch(pos, p.Lx, R0, p.R, EPS) is None


@pytest.mark.parametrize("angle,k,m", [(30.0, 1, 3), (50.0, 0, 2), (50.0, 4, 6), (60.0, 2, 4)])
def test_a_flat_arch_on_the_hopper_rows_is_found(angle, k, m):
    p, mobile, fixed = _hopper_arch(angle, k, m)
    p.validate()
    _no_overlap(mobile, fixed, p.Lx)
    _check_hopper_arch(p, mobile, fixed, np.arange(m + 1)[::-1])


def test_a_hopper_arch_above_the_papers_window_is_found():
    """A steep hopper (70 degrees): an arch on its 14th grains stands higher than 12
    diameters, outside the paper's window; the window reaches 12 diameters above the
    highest fixed grain within its x range, so the arch is found."""
    p, mobile, fixed = _hopper_arch(70.0, 14, 9, Lx=26.0)
    p.validate()
    _no_overlap(mobile, fixed, p.Lx)
    assert mobile[0, 1] > WINDOW_DIAMETERS * D0
    _check_hopper_arch(p, mobile, fixed, np.arange(len(mobile)))
    # a floor grain beside each side of the seam: bases too, with no chain between them
    pos = np.vstack([mobile, [(R0 + 0.05, R0), (p.Lx - R0 - 0.05, R0)]])
    _no_overlap(pos, fixed, p.Lx)
    assert find_arch(pos, p.Lx, R0, p.R, EPS, fixed=fixed).tolist() == list(range(len(mobile)))


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(st.floats(25.0, 75.0), st.integers(0, 10), st.integers(1, 8), st.floats(-25.0, 25.0),
       st.randoms(use_true_random=False))
def test_any_flat_hopper_arch_is_found_in_any_order(angle, k, m, tilt, rnd):
    """Hopper angles 25-75 degrees, the arch on any grain of the rows, 2 to 9 grains, its
    ends anywhere on the grain they rest on that keeps clear of its neighbours: found,
    whatever the grains' order, with its size and span, as by the brute-force twin."""
    assume(90.0 - angle + tilt > 5.0)
    try:
        p, mobile, fixed = _hopper_arch(angle, k, m, tilt)
        p.validate()
    except Exception:
        assume(False)
    assume(k < len(fixed) // 2 and p.R > 0.3)
    assume(first_overlap(np.vstack([mobile, fixed]), p.Lx, D0 - EPS) is None)
    order = np.arange(m + 1)
    rnd.shuffle(order)
    _check_hopper_arch(p, mobile, fixed, order)


def _obstacle():
    p = params(Lx=20.0, Ly=50.0, N=6, R=1.5, obstacle_height=4.0, obstacle_diameter=4.0)
    p.validate()
    return p, p.fixed_grains()


def _under_the_ring(xc, R):
    """A four-grain arch from floor to floor over the hole (tests/test_arch.py)."""
    a, b = (xc - R - 0.2, R0), (xc + R + 0.2, R0)
    hx = (b[0] - a[0] - D0) / 2
    p1 = (a[0] + hx, R0 + math.sqrt(D0 * D0 - hx * hx))
    return [a, p1, (p1[0] + D0, p1[1]), b]


def _on_the_ring(fixed, xc):
    """Two touching grains on the ring's top: one resting on its two highest grains
    (x = xc, a left base), one on the right of the two (a right base)."""
    top = fixed[np.argsort(fixed[:, 1])[-2:]]
    top = top[np.argsort(top[:, 0])]
    half = 0.5 * (top[1, 0] - top[0, 0])
    t = (xc, top[0, 1] + math.sqrt(D0 * D0 - half * half))
    g = top[1]                                         # right top grain: intersection of the circles
    mid = 0.5 * (np.array(t) + g)
    u = (g - np.array(t)) / np.hypot(*(g - np.array(t)))
    h = math.sqrt(D0 * D0 - (0.5 * np.hypot(*(g - np.array(t)))) ** 2)
    s = mid + h * np.array([u[1], -u[0]])
    s = s if s[1] > mid[1] else mid - h * np.array([u[1], -u[0]])
    return [t, tuple(s)]


def test_an_arch_under_an_obstacle_and_one_across_its_top():
    """Obstacle above the hole: the floor-to-floor arch under the ring is the arch (size 4,
    its span), though two grains on the ring's top make a chain from a left base to a right
    base too; without the grains under the ring, that chain across the top is the arch
    (docs/model.md: the lowest chain from side to side when the clog stands beside the ring)."""
    p, fixed = _obstacle()
    xc = p.Lx / 2
    under, over = _under_the_ring(xc, p.R), _on_the_ring(fixed, xc)
    pos = np.array(over + under)
    _no_overlap(pos, fixed, p.Lx)
    chain = find_arch(pos, p.Lx, R0, p.R, EPS, fixed=fixed)
    assert chain.tolist() == [2, 3, 4, 5]
    size, span = arch_stats(pos, p.Lx, R0, p.R, EPS, fixed=fixed)
    assert size == 4 and span == pytest.approx(pos[5, 0] - pos[2, 0], rel=1e-12)
    assert _dense_arch(pos, fixed, p.Lx, R0, p.R, EPS, ETA).tolist() == chain.tolist()
    pos = np.array(over + [under[0], under[3]])         # the floor grains cannot reach each other
    assert find_arch(pos, p.Lx, R0, p.R, EPS, fixed=fixed).tolist() == [0, 1]
    size, span = arch_stats(pos, p.Lx, R0, p.R, EPS, fixed=fixed)
    assert size == 2 and span == pytest.approx(pos[1, 0] - pos[0, 0], rel=1e-12)
    assert find_arch(pos, p.Lx, R0, p.R, EPS) is None


def test_links_are_contacts_of_mobile_grains_only():
    """A fixed grain touching the arch is not in it; a fixed keystone joins no chain."""
    Lx, R = 20.0, 1.0
    xc = Lx / 2
    a, b = (xc - 1.2, R0), (xc + 1.2, R0)
    k = (xc, R0 + math.sqrt(D0 * D0 - 1.2 ** 2))        # touches both bases
    beside = np.array([(k[0] - D0 * math.cos(0.9), k[1] + D0 * math.sin(0.9))])  # touches k
    pos = np.array([a, k, b])
    _no_overlap(pos, beside, Lx)
    assert find_arch(pos, Lx, R0, R, EPS, fixed=beside).tolist() == [0, 1, 2]
    size, span = arch_stats(pos, Lx, R0, R, EPS, fixed=beside)
    assert size == 3 and span == pytest.approx(2.4, rel=1e-12)
    # the keystone fixed: the two bases touch only through it
    pos = np.array([a, b])
    assert find_arch(pos, Lx, R0, R, EPS, fixed=np.array([k])) is None
    assert arch_stats(pos, Lx, R0, R, EPS, fixed=np.array([k]))[0] == 0


@pytest.mark.parametrize("dy,eta,found", [(2 * ETA, None, True), (0.5 * ETA, None, False),
                                          (2e-7, None, True), (2e-7, 4e-7, False), (0.0, None, False)])
def test_a_base_rests_on_a_fixed_grain_more_than_eta_below(dy, eta, found):
    """Two touching grains in mid-air, each beside a fixed grain whose centre lies ``dy``
    below its own: they are an arch only if dy > eta (the given eta, else eta_of(eps))."""
    Lx, R, h = 20.0, 1.0, 6.0
    xc = Lx / 2
    pos = np.array([(xc - R0, h), (xc + R0, h)])
    w = math.sqrt(D0 * D0 - dy * dy)
    fixed = np.array([(xc - R0 - w, h - dy), (xc + R0 + w, h - dy)])
    chain = find_arch(pos, Lx, R0, R, EPS, fixed=fixed, eta=eta)
    assert (chain is not None) == found
    if found:
        assert chain.tolist() == [0, 1]


def test_a_base_rests_on_a_fixed_grain_across_the_seam():
    """A narrow bin (the window spans the seam): a grain at x = 0.1 rests on a fixed grain
    just left of the seam, at x = Lx - 0.3 (minimum image)."""
    Lx = 6.0
    pos = np.array([(0.1, 5.0)])
    fixed = np.array([(Lx - 0.3, 5.0 - math.sqrt(D0 * D0 - 0.16))])
    held = arch._on_fixed(pos[:, 0], pos[:, 1], fixed, Lx, R0, EPS, ETA)
    assert held.tolist() == [True]
    fixed[0, 0] = Lx - 0.31
    assert arch._on_fixed(pos[:, 0], pos[:, 1], fixed, Lx, R0, EPS, ETA).tolist() == [False]


def test_no_fixed_grain_holds_a_base_across_smooth_walls():
    """A fixed grain touching the left wall and a grain touching the right one, 1e-3
    higher: 2r + 1.7e-6 apart through the periodic seam, so it rests on it in the
    periodic bin; between smooth walls there is no image, for the arch's bases as for
    the engine's feet (feet._on_fixed, through kparams.XPER)."""
    from granclog.engine import feet, grid
    from granclog.engine import kparams as kp

    Lx = 10.0
    fixed = np.array([(R0, 3.0)])
    pos = np.array([(Lx - R0, 3.001)])
    for walls, held in (("periodic", True), ("smooth", False)):
        period = Lx if walls == "periodic" else math.inf
        assert arch._on_fixed(pos[:, 0], pos[:, 1], fixed, period, R0, EPS, ETA).tolist() == [held]
        fp, ip = kp.pack(Lx, 20.0, 1, R0, 1.0, "corner", 0.1, EPS, 1000, n_fixed=1, walls=walls)
        cells = grid.new_grid(ip[kp.NCX], ip[kp.NCY])
        allpos = np.vstack([pos, fixed])
        assert grid.grid_build(allpos, 1, cells, np.full(2, -1, np.int64),
                               np.full(ip[kp.NCX], -1, np.int64), fp, ip) == 0
        assert feet._on_fixed(pos[0, 0], pos[0, 1], cells, fp, ip) == held


# ---------------------------------------------------------------- real piles


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_real_piles_among_fixed_grains_match_the_twin_and_the_feet_are_bases(kind):
    """After every avalanche of a small scene with fixed grains: the chain is the brute-force
    twin's, every link is a contact of two mobile grains, the feet the dynamics would
    delete are bases of their sides, and Engine.last_arch (measure.arches) is arch_stats
    of the pile with the scene's fixed grains."""
    p = params(**KINDS[kind])
    e = Engine(p, 5, MeasureSpec(arches=True, contact_angles=False))
    e.deposit(p.N)
    e.open_hole()
    e.begin_measurement()
    fixed = e.fixed_positions
    found = 0
    for _ in range(10):
        pos = e.positions.copy()
        chain = find_arch(pos, p.Lx, R0, p.R, EPS, fixed=fixed, eta=p.shortest_move(), walls=p.walls)
        twin = _dense_arch(pos, fixed, p.Lx, R0, p.R, EPS, p.shortest_move())
        assert (chain is None) == (twin is None)
        if chain is not None:
            found += 1
            assert chain.tolist() == twin.tolist()
            assert np.all(chain < p.N)
            rel = min_image(pos[chain, 0] - p.Lx / 2, p.Lx)
            assert np.all(np.hypot(np.diff(rel), np.diff(pos[chain, 1])) <= D0 + EPS)
        x, y = pos[:, 0], pos[:, 1]
        rel = min_image(x - p.Lx / 2, p.Lx)
        left, right = arch._bases(x, y, rel, p.Lx, R0, p.R, EPS, p.edge)
        held = arch._on_fixed(x, y, fixed, p.Lx, R0, EPS, p.shortest_move())
        lf, rf = e.feet()
        assert lf < 0 or (left | (held & (rel <= 0)))[lf]
        assert rf < 0 or (right | (held & (rel > 0)))[rf]
        want = arch_stats(pos, p.Lx, R0, p.R, EPS, p.edge, fixed, p.shortest_move(), p.walls)
        e.avalanche()
        assert e.last_arch[0] == want[0]
        assert e.last_arch[1] == want[1] or (math.isnan(want[1]) and math.isnan(e.last_arch[1]))
    assert found >= 5, found


@pytest.mark.parametrize("Lx,R,edge", [(20.0, 1.0, "corner"), (20.0, 0.6, "corner"),
                                       (34.0, 1.5, "corner"), (20.0, 1.5, "line")])
def test_the_papers_bin_gives_the_arch_of_the_code_before(Lx, R, edge):
    """Without fixed grains (fixed None, or (0, 2) as Engine.fixed_positions is in the
    paper's bin), the very chain of the search before fixed grains, and the engine records
    its size and span bit for bit."""
    N = int(14 * Lx / D0)
    p = EngineParams(Lx=Lx, Ly=60.0, N=N, R=R, edge=edge)
    e = Engine(p, 3, MeasureSpec(arches=True, contact_angles=False))
    e.deposit(N)
    e.open_hole()
    e.begin_measurement()
    assert e.fixed_positions.shape == (0, 2)
    found = 0
    for _ in range(10):
        pos = e.positions.copy()
        old = _find_arch_before(pos, Lx, p.radius, R, p.epsilon, edge)
        for fixed in (None, e.fixed_positions, np.zeros((0, 2))):
            new = find_arch(pos, Lx, p.radius, R, p.epsilon, edge, fixed)
            assert (new is None) == (old is None)
            if new is not None:
                assert new.tolist() == old.tolist()
        found += old is not None
        want = _arch_stats_before(pos, Lx, p.radius, R, p.epsilon, edge)
        e.avalanche()
        assert e.last_arch[0] == want[0]
        assert np.float64(e.last_arch[1]).tobytes() == np.float64(want[1]).tobytes()
    assert found >= 3, found


def test_a_run_file_records_the_arches_of_its_piles(tmp_path):
    """The arches a run records (measure.arches) are those of its stored piles: the arch
    of avalanche s + 1 is the one of the snapshot at s, found with the run file's fixed
    grains in a hopper and as the code before found it in the paper's bin."""
    from granclog.config import parse_config
    from granclog.runner.experiment import run_experiment
    from granclog.store import load_run
    from tests.conftest import SMALL_TOML

    base = (SMALL_TOML.replace("snapshot_every = 10", "snapshot_every = 1\narches = true")
            .replace("avalanches = 40", "avalanches = 12").replace("N = 150", "N = 120"))
    hopper = base.replace("[protocol]", "[scene]\nhopper.angle_deg = 50.0\n\n[protocol]")
    for toml, name in ((base, "plain"), (hopper, "hopper")):
        cfg = parse_config(toml)
        path = tmp_path / f"{name}.h5"
        run_experiment(cfg, path, quiet=True)
        d = load_run(path)
        p = cfg.engine_params()
        np.testing.assert_array_equal(d.fixed, p.fixed_grains())
        assert (len(d.fixed) > 0) == (name == "hopper")
        steps = list(d.observable_steps)
        checked = 0
        for k, s in enumerate(d.snapshot_steps):
            if s + 1 not in steps:
                continue
            i = steps.index(s + 1)
            pile = np.asarray(d.snapshots[k])
            if name == "plain":
                want = _arch_stats_before(pile, p.Lx, p.radius, p.R, p.epsilon, p.edge)
            else:
                want = arch_stats(pile, p.Lx, p.radius, p.R, p.epsilon, p.edge, d.fixed, p.shortest_move())
            assert d.observables["arch_size"][i] == want[0]
            got = d.observables["arch_span"][i]
            assert got == want[1] or (math.isnan(got) and math.isnan(want[1]))
            checked += 1
        assert checked >= 8
        if name == "hopper":
            sizes = d.observables["arch_size"]
            assert (sizes > 0).mean() > 0.5 and sizes.max() < 15, sizes
