"""Where numba keeps the engine's compiled kernels (``progress.engine_cache_folder``):
fails if numba drops ``Dispatcher.stats.cache_path`` or moves the cache files."""
import os

import numba

from granclog.engine import Engine, EngineParams
from granclog.progress import engine_cache_folder, kernels_cached


def test_the_engine_kernels_are_where_the_progress_looks():
    e = Engine(EngineParams(Lx=12.0, Ly=40.0, N=20, R=1.5), seed=1)
    e.deposit(20)                                    # compiles or loads the deposit kernels
    folder = engine_cache_folder()
    assert folder is not None and os.path.dirname(folder) == numba.config.CACHE_DIR
    files = os.listdir(folder)
    assert any(f.startswith("deposit.") and f.endswith(".nbi") for f in files), files
    assert kernels_cached()
