"""The kernels run in pure Python (NUMBA_DISABLE_JIT=1) and make the same trajectory.

So they can be stepped through in a debugger and covered line by line; the bit
scan of the bucket queue has a pure-Python twin for that (engine.queue).
"""
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

PROBE = """
import hashlib

from granclog.engine import Engine, EngineParams
for schedule in ("active", "sweep"):
    p = EngineParams(Lx=12.0, Ly=30.0, N=60, R=1.5, schedule=schedule)
    e = Engine(p, 3)
    e.deposit(p.N)
    recs = [e.open_hole()] + [e.avalanche() for _ in range(8)]
    print(hashlib.sha256(e.positions.tobytes() + repr(recs).encode()).hexdigest())
"""


def _run(code, disable_jit, *args):
    env = dict(os.environ, NUMBA_DISABLE_JIT="1" if disable_jit else "0")
    return subprocess.run([sys.executable, *args, "-c", code] if code else [sys.executable, *args],
                          cwd=REPO, env=env, capture_output=True, text=True, timeout=900)


def test_pure_python_kernels_make_the_compiled_trajectory():
    pure = _run(PROBE, True)
    assert pure.returncode == 0, pure.stderr
    assert pure.stderr == ""                      # no overflow warnings from the wrapping hash
    compiled = _run(PROBE, False)
    assert compiled.returncode == 0, compiled.stderr
    lines = pure.stdout.split()
    assert len(lines) == 2 and lines[0] == lines[1]   # the two schedulers agree
    assert lines == compiled.stdout.split()


def test_queue_tests_pass_without_jit():
    r = _run(None, True, "-m", "pytest", "-q", "-p", "no:cacheprovider", "tests/test_queue.py")
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
