"""Progress reporting: tqdm bars on a terminal, a log line every ~10 s otherwise.

Rates and ETAs start at the first unit of work, not when the bar is made: the
first unit of a stage pays for loading (or, on a first run, compiling) the
numba kernels, and counting it made the first estimates of a five-minute run
read "ETA 1284s".  :func:`compile_notice` says on stderr when the kernels are
about to be compiled (a cold numba cache).
"""

from __future__ import annotations

import os
import sys
import time

__all__ = ["Progress", "COMPILE_MESSAGE", "engine_cache_folder", "kernels_cached", "compile_notice"]

#: printed (on stderr) before a run that has to compile the numba kernels first
COMPILE_MESSAGE = "granclog: compiling the numba kernels (once, about 30 s)..."


def engine_cache_folder() -> str | None:
    """The folder of numba's on-disk cache that holds the engine's kernels, or None
    when numba compiles nothing (``NUMBA_DISABLE_JIT=1``).

    numba keeps the kernels of each source folder in a subfolder of its own, named
    by a hash of that folder's path, and has no public function that names it; a
    kernel's dispatcher shows it as ``stats.cache_path`` (a public property, no
    underscore name of numba is used). ``tests/test_numba_cache.py`` fails if numba
    moves the kernels elsewhere or drops the property.
    """
    from granclog.engine import avalanche  # sets numba.config.CACHE_DIR (engine._jit)

    stats = getattr(avalanche.run_avalanche, "stats", None)
    return None if stats is None else stats.cache_path


def kernels_cached(cache_dir: str | None = None) -> bool:
    """Whether numba's on-disk cache holds compiled granclog kernels.

    Parameters
    ----------
    cache_dir : str, optional
        The cache folder; default ``numba.config.CACHE_DIR`` as set by
        ``granclog.engine._jit`` (``$NUMBA_CACHE_DIR/granclog-<hash of the kernel
        sources>``, so a changed kernel source is a new, empty folder).

    Returns
    -------
    bool
        True if the folder holds numba index files (``*.nbi``) of the engine's
        kernels (the modules of ``granclog/engine/``) for this installation's
        source folder (:func:`engine_cache_folder`; the whole cache folder where
        numba compiles nothing); False for a missing or empty folder, where the
        first run compiles them.
    """
    import numba

    sub = engine_cache_folder()
    if cache_dir is None:
        cache_dir = numba.config.CACHE_DIR
    if not cache_dir or not os.path.isdir(cache_dir):
        return False
    folder = cache_dir if sub is None else os.path.join(cache_dir, os.path.basename(sub))
    import granclog.engine

    here = os.path.dirname(os.path.abspath(granclog.engine.__file__))
    kernels = {name[:-3] for name in os.listdir(here) if name.endswith(".py")}
    for _root, _dirs, files in os.walk(folder):
        # index files of the engine's kernel modules mean a compiled engine
        if any(f.endswith(".nbi") and f.split(".")[0] in kernels for f in files):
            return True
    return False


def compile_notice(stream=None) -> bool:
    """Print :data:`COMPILE_MESSAGE` if the numba kernels are not cached yet.

    Parameters
    ----------
    stream : file, optional
        Default ``sys.stderr``.

    Returns
    -------
    bool
        True if the message was printed (the cache was cold).
    """
    if kernels_cached():
        return False
    print(COMPILE_MESSAGE, file=stream if stream is not None else sys.stderr, flush=True)
    return True


class Progress:
    """One stage's progress (deposition, burn-in, measurement).

    Parameters
    ----------
    desc : str
        The stage's name, shown before the counts.
    total : int
        Units of the stage.
    unit : str
        Name of a unit ("aval", "grain").
    initial : int
        Units already done (a resumed run).
    quiet : bool
        Silence everything.
    log_every : float
        When ``stream`` is not a terminal, a plain line is logged every
        ``log_every`` seconds (and at the end) instead of drawing a bar.
    stream : file, optional
        Default ``sys.stderr``.
    clock : callable, optional
        Seconds, monotonic (default ``time.monotonic``; for tests).

    Notes
    -----
    ``update(n, rho=...)`` advances by ``n`` units; ``rho`` is the running mean
    outflow shown as ``<rho>``.  The rate (and so the ETA) is measured from the
    end of the first update on, so the time of the first unit, which includes
    loading or compiling the numba kernels, does not enter it; until a second
    update the ETA reads "?".  On a terminal the bar appears with the first
    update for the same reason.
    """

    def __init__(self, desc: str, total: int, *, unit: str = "aval", initial: int = 0,
                 quiet: bool = False, log_every: float = 10.0, stream=None, clock=None):
        self.desc = desc
        self.total = int(total)
        self.unit = unit
        self.n = int(initial)
        self.quiet = quiet
        self.stream = stream if stream is not None else sys.stderr
        self.log_every = log_every
        self.rho = None
        self._clock = clock or time.monotonic
        self._bar = None
        self._t0 = self._clock()
        self._t_first = None  # clock and count at the end of the first update: the rate starts there
        self._n_first = self.n
        self._last_log = self._t0
        self._logged_n = None
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)()) and not quiet

    def update(self, n: int = 1, rho: float | None = None) -> None:
        """Advance by ``n`` units; ``rho``: the running mean outflow to show."""
        self.n += n
        if rho is not None:
            self.rho = rho
        if self.quiet:
            return
        now = self._clock()
        first = self._t_first is None
        if first:
            self._t_first, self._n_first = now, self.n
        if self._tty:
            if self._bar is None:  # made now, so that tqdm's rate starts after the first unit
                from tqdm import tqdm

                self._bar = tqdm(total=self.total, initial=self.n, desc=self.desc, unit=self.unit,
                                 file=self.stream, dynamic_ncols=True, smoothing=0.05)
            elif n:
                self._bar.update(n)
            if rho is not None:
                self._bar.set_postfix_str(f"<rho>={rho:.3f}", refresh=first)
            return
        if now - self._last_log >= self.log_every:
            self._last_log = now
            self._log(now)

    def rate(self, now: float | None = None) -> float | None:
        """Units per second since the end of the first update; None before a second one."""
        now = self._clock() if now is None else now
        if self._t_first is None or self.n <= self._n_first or now <= self._t_first:
            return None
        return (self.n - self._n_first) / (now - self._t_first)

    def _log(self, now: float) -> None:
        if self._logged_n == self.n and self.n >= self.total:
            return  # the final count is on the screen already
        self._logged_n = self.n
        rate = self.rate(now)
        left = self.total - self.n
        if rate:
            speed = f"{rate:.1f} {self.unit}/s, ETA {left / rate:.0f}s"
        elif left <= 0:
            speed = f"done in {now - self._t0:.1f} s"
        else:
            speed = f"? {self.unit}/s, ETA ?"
        rho = f" <rho>={self.rho:.3f}" if self.rho is not None else ""
        print(f"granclog: {self.desc}: {self.n}/{self.total} {self.unit} ({speed}){rho}",
              file=self.stream, flush=True)

    def close(self) -> None:
        """End the stage: close the bar, or log the last line."""
        if self.quiet:
            return
        if self._tty:
            if self._bar is not None:
                self._bar.close()
                self._bar = None
        else:
            self._log(self._clock())
        self.quiet = True

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
