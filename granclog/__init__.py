"""granclog: Manna-Herrmann pseudo-dynamics of granular outflow, clogging and internal avalanches."""

__version__ = "0.1.0"

#: The version of the model's dynamics: which trajectories a run file's engine
#: makes. Bumped, in a commit of its own, by every change that alters a
#: trajectory; run files record it, and a file of another version is never
#: resumed, extended or pooled with this one (docs/model.md lists the versions).
MODEL_VERSION = 2


def __getattr__(name):
    """``granclog.load_run``: read a run file (``granclog.store.load_run``), imported
    on first use so that ``import granclog`` stays light."""
    if name == "load_run":
        from granclog.store import load_run

        return load_run
    raise AttributeError(f"module 'granclog' has no attribute {name!r}")
