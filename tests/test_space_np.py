"""The numpy twins of ``engine.space_np`` decide as the numba rules of ``engine.space``
(hypothesis: random inputs, bit for bit)."""
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from granclog.engine import kparams as kp
from granclog.engine import space, space_np

R0 = 1 / math.sqrt(2)
finite = dict(allow_nan=False, allow_infinity=False)


@st.composite
def scenes(draw):
    Lx = draw(st.floats(8.0, 60.0, **finite))
    R = draw(st.one_of(st.just(0.0), st.floats(0.0, 0.45 * Lx, **finite)))
    edge = draw(st.sampled_from(["corner", "line"]))
    eps = draw(st.sampled_from([1e-12, 1e-6, 1e-3]))
    fp, ip = kp.pack(Lx, 40.0, 1, R0, R, edge, 0.1, eps, 1)
    return Lx, R, edge, eps, fp, ip


def _points(draw, Lx, R):
    """Centres near the hole's edges, the floor and the seam, and anywhere in the bin."""
    xc = 0.5 * Lx
    x = draw(st.one_of(st.floats(0.0, Lx, exclude_max=True, **finite),
                       st.sampled_from([xc - R, xc + R, xc, 0.0, np.nextafter(Lx, 0.0)]),
                       st.floats(xc - R - 1e-6, xc - R + 1e-6, **finite)))
    y = draw(st.one_of(st.floats(1e-9, 3.0, **finite), st.sampled_from([R0, R0 + 1e-6, R0 - 1e-6])))
    return x, y


@settings(max_examples=300, deadline=None)
@given(st.floats(-1.4, 1.4, **finite), st.floats(0.5, 100.0, **finite))
def test_min_image_twin(f, Lx):
    dx = f * Lx
    assert float(space_np.min_image(dx, Lx)) == space.min_image(dx, Lx)


@settings(max_examples=300, deadline=None)
@given(scenes(), st.data())
def test_floor_and_edge_twins(scene, data):
    Lx, R, edge, eps, fp, ip = scene
    x, y = _points(data.draw, Lx, R)
    assert bool(space_np.floor_under(x, Lx, R, edge)) == space.floor_under(x, fp, ip)
    assert int(space_np.floor_state(x, y, Lx, R0, R, edge, eps)) == space.floor_state(x, y, fp, ip)
    assert space_np.has_edges(R, edge) == space.has_edges(fp, ip)
    for side in (0, 1):
        assert float(space_np.edge_dx(x, side, Lx, R)) == space.edge_dx(x, side, fp)
        assert bool(space_np.touches_edge(x, y, side, Lx, R0, R, edge, eps)) == \
            space.touches_edge(x, y, side, fp, ip)


def test_twins_are_elementwise():
    """Arrays in, arrays out, element by element as the scalar rule."""
    Lx, R, eps = 20.0, 1.5, 1e-6
    fp, ip = kp.pack(Lx, 40.0, 1, R0, R, "corner", 0.1, eps, 1)
    rng = np.random.default_rng(3)
    x, y = rng.uniform(0, Lx, 200), rng.uniform(0, 2, 200)
    got = space_np.floor_state(x, y, Lx, R0, R, "corner", eps)
    assert got.tolist() == [space.floor_state(a, b, fp, ip) for a, b in zip(x, y)]
    dx = rng.uniform(-1.4 * Lx, 1.4 * Lx, 200)
    assert space_np.min_image(dx, Lx).tolist() == [space.min_image(v, Lx) for v in dx]


def test_importing_the_twins_loads_no_numba():
    import subprocess
    import sys

    code = "import sys, granclog.engine.space_np; assert 'numba' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)
