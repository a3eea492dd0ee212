"""A run file found at the output path: is it finished, may it be resumed, and resuming it.

A file there is judged before anything runs (:func:`check_existing`): it must be
a readable run file (:func:`granclog.store.load_run`) of this model version and
config whose stored pile is valid (:func:`granclog.store.check_state`); any
problem is a one-line FileFormatError naming the file (exit 2), with the advice
to move it away (:func:`bad_run_file`).  :func:`restore` rebuilds the run from
it and says in one ``warning:`` line on stderr (:func:`warn`) when the file was
of an older schema or last written with other versions of granclog, Python or
the numerical packages.  :func:`is_complete` tells a sweep whether a file is a
finished run of a config.
"""

from __future__ import annotations

import sys

import numpy as np

from granclog import MODEL_VERSION
from granclog.errors import ConfigError, FileFormatError, ModelVersionError
from granclog.store import STAGES, check_state, load_run, provenance_changes, require_model_version

__all__ = ["config_mismatch", "is_complete", "check_existing", "reached", "restore",
           "bad_run_file", "warn"]

#: what to do about a run file that cannot be resumed
MOVE_AWAY = "move it away and run again to start this run afresh"


def bad_run_file(exc: FileFormatError) -> FileFormatError:
    """``exc`` with the advice for a file at the output path that cannot be resumed."""
    if isinstance(exc, ModelVersionError):  # says what to do already
        return exc
    return FileFormatError(f"{exc}; {MOVE_AWAY}")


def warn(message: str) -> None:
    """A warning: one line on stderr (also when quiet, which silences progress only)."""
    print(f"warning: {message}", file=sys.stderr, flush=True)


def _stage_index(stage: str) -> int:
    return STAGES.index(stage)


def config_mismatch(cfg, stored, path) -> ConfigError | None:
    """A ConfigError naming the first key where ``cfg`` and the file's config differ.

    Parameters
    ----------
    cfg : granclog.config.Config
        The config asked for.
    stored : granclog.config.Config
        The config stored in the run file.
    path : str or Path
        The run file, for the message.

    Returns
    -------
    ConfigError or None
        Keyed by the first differing key of :meth:`Config.diff` (the keys of
        ``config.RESUME_EXEMPT`` may differ), with both values and the number
        of further differing keys in the message; None when nothing differs.
        It is returned, not raised.
    """
    diffs = cfg.diff(stored)
    if not diffs:
        return None
    key = diffs[0]
    mine, theirs = cfg.flat()[key], stored.flat()[key]
    more = f" (and {len(diffs) - 1} more keys)" if len(diffs) > 1 else ""
    return ConfigError(
        key,
        f"{mine!r} differs from {theirs!r} stored in {path}{more}; resume with the same "
        "config, or write to a new file with -o",
    )


def is_complete(path, cfg) -> bool:
    """True if ``path`` is a readable, finished run of exactly ``cfg``.

    Parameters
    ----------
    path : str or Path
        A run file (it need not exist).
    cfg : granclog.config.Config
        The config of the run.

    Returns
    -------
    bool
        True when the file is at stage ``"done"``, was made by this model
        version, its config equals ``cfg`` (but for the keys of
        ``config.RESUME_EXEMPT``), it holds exactly
        ``cfg.protocol.avalanches`` measured avalanches and its last
        snapshot is the pile after its last avalanche.  False otherwise, also
        for a missing or unreadable file or a stored config that does not
        parse (nothing is raised for those).
    """
    try:
        data = load_run(path, arrays=False)
        stored = data.config_obj()
    except (FileFormatError, ConfigError):
        return False
    if data.stage != "done" or cfg.diff(stored) or data.model_version != MODEL_VERSION:
        return False
    A = cfg.protocol.avalanches
    return (
        data.n_measured == A
        and int(data.counters.get("measured", -1)) == A
        and len(data.snapshot_steps) > 0
        and int(data.snapshot_steps[-1]) == int(data.counters.get("engine_avalanches", 0)) - 1
    )


def reached(stage: str, counters: dict, until: str, avalanches: int) -> bool:
    """Has a run file at ``stage`` with ``counters`` gone as far as ``until`` (a target of
    ``avalanches`` measured avalanches)?"""
    if until == "done":
        # a finished run asked for more avalanches is not done (it is extended)
        return stage == "done" and int(counters["measured"]) >= avalanches
    if until == "burnin":
        return _stage_index(stage) >= _stage_index("measure")
    # init
    return _stage_index(stage) >= _stage_index("burnin")


def check_existing(cfg, out):
    """The run file at ``out``, checked to be a resumable run of ``cfg``.

    Returns
    -------
    granclog.store.RunData
        Without its snapshots (the runner needs none).

    Raises
    ------
    FileFormatError
        Not a readable run file, or its stored pile is not valid;
        :class:`ModelVersionError` when another model version made it.
    ConfigError
        Its config differs from ``cfg`` (:func:`config_mismatch`), or
        ``cfg.protocol.avalanches`` is below what it has measured.
    """
    try:
        data = load_run(out, lazy_snapshots=True)  # the runner needs no snapshots
    except FileFormatError as exc:
        raise bad_run_file(exc) from None
    require_model_version(data, "resume or extend")
    err = config_mismatch(cfg, data.config_obj(), out)
    if err is not None:
        raise err
    n, A = int(data.counters.get("measured", 0)), cfg.protocol.avalanches
    if A < n:
        raise ConfigError("protocol.avalanches", f"{A} is below the {n} avalanches already "
                          f"measured in {out}; ask for at least {n}, or write to a new "
                          "file with -o")
    try:
        check_state(data)
    except FileFormatError as exc:
        raise bad_run_file(exc) from None
    return data


def restore(params, cfg, out, data, measure):
    """The run of the checked file ``data`` (:func:`check_existing`) at ``out``, rebuilt.

    Returns
    -------
    engine : granclog.engine.Engine
        Restored from the file's engine state, with ``params``, ``cfg.seed``
        and ``measure``.
    own_hist : dict
        The runner's own histograms (``angles_initial``).
    stage : str
        The stage to go on with: the file's, or ``"measure"`` for a finished
        run asked for more avalanches (it is extended).
    counters : dict
        The runner's counters (the file's, without the engine's).

    Raises
    ------
    FileFormatError
        The engine state cannot be restored (a damaged file).
    """
    from granclog.engine import Engine
    from granclog.errors import EngineError

    try:
        engine = Engine.from_state(params, cfg.seed, measure, data.engine_state)
        own_hist = {"angles_initial": np.array(data.histograms["angles_initial"])}
    except (KeyError, ValueError, TypeError, IndexError, EngineError) as exc:
        raise bad_run_file(FileFormatError(
            f"{out}: damaged run file: the engine state cannot be restored "
            f"({type(exc).__name__}: {exc})")) from None
    stage = data.stage
    counters = data.runner_counters
    if data.migrated:
        warn(data.migrated)
    changed = provenance_changes(data)
    if changed:
        warn(f"{out}: last written with other versions ({changed}); going on with "
             "the same model version")
    if stage == "done" and counters["measured"] < cfg.protocol.avalanches:
        stage = "measure"   # extend: the engine state is exactly where it stopped
    return engine, own_hist, stage, counters
