"""The engine: the model's dynamics, as pure numba kernels behind the ``Engine`` class.

``EngineParams`` and ``MeasureSpec`` (:mod:`granclog.engine.params`) import no
numba; ``Engine`` and the kernels are imported on first use, so that checking a
config costs no compilation.
"""
from .params import EngineParams, MeasureSpec

__all__ = ["RECORD_FIELDS", "AvalancheRecord", "Engine", "EngineParams", "MeasureSpec", "Trace"]


def __getattr__(name):
    if name in ("Engine", "AvalancheRecord", "RECORD_FIELDS", "Trace"):
        from . import core

        return getattr(core, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
