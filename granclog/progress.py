"""Progress reporting: tqdm bars on a terminal, a log line every ~10 s otherwise."""

from __future__ import annotations

import sys
import time


class Progress:
    """One stage's progress (deposition, burn-in, measurement).

    ``update(n, rho=...)`` advances by ``n`` units; ``rho`` is the running
    mean outflow shown as ``<rho>``.  ``quiet`` silences everything.  When
    stderr is not a terminal, a plain line is logged every ``log_every``
    seconds (and at the end) instead of drawing a bar.
    """

    def __init__(self, desc: str, total: int, *, unit: str = "aval", initial: int = 0,
                 quiet: bool = False, log_every: float = 10.0, stream=None):
        self.desc = desc
        self.total = int(total)
        self.unit = unit
        self.n = int(initial)
        self.quiet = quiet
        self.stream = stream if stream is not None else sys.stderr
        self.log_every = log_every
        self.rho = None
        self._bar = None
        self._t0 = time.monotonic()
        self._n0 = self.n
        self._last_log = self._t0
        if quiet:
            return
        isatty = getattr(self.stream, "isatty", lambda: False)()
        if isatty:
            from tqdm import tqdm

            self._bar = tqdm(total=self.total, initial=self.n, desc=desc, unit=unit,
                             file=self.stream, dynamic_ncols=True, smoothing=0.05)

    def update(self, n: int = 1, rho: float | None = None) -> None:
        self.n += n
        if rho is not None:
            self.rho = rho
        if self.quiet:
            return
        if self._bar is not None:
            if rho is not None:
                self._bar.set_postfix_str(f"<rho>={rho:.3f}", refresh=False)
            self._bar.update(n)
            return
        now = time.monotonic()
        if now - self._last_log >= self.log_every:
            self._last_log = now
            self._log(now)

    def _log(self, now: float) -> None:
        dt = now - self._t0
        rate = (self.n - self._n0) / dt if dt > 0 else 0.0
        left = self.total - self.n
        eta = f"{left / rate:.0f}s" if rate > 0 else "?"
        rho = f" <rho>={self.rho:.3f}" if self.rho is not None else ""
        print(f"granclog: {self.desc}: {self.n}/{self.total} {self.unit} "
              f"({rate:.1f} {self.unit}/s, ETA {eta}){rho}", file=self.stream, flush=True)

    def close(self) -> None:
        if self.quiet:
            return
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        else:
            self._log(time.monotonic())
        self.quiet = True

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
