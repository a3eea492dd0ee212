"""The engine: the model's dynamics, as pure numba kernels behind the ``Engine`` class."""
from .core import RECORD_FIELDS, AvalancheRecord, Engine, EngineParams, MeasureSpec

__all__ = ["RECORD_FIELDS", "AvalancheRecord", "Engine", "EngineParams", "MeasureSpec"]
