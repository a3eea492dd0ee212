"""The frames of a replay: the pile after every time step of traced avalanches.

:class:`FrameBuilder` turns the traces of consecutive avalanches
(:class:`granclog.engine.Trace`) into a :class:`Replay`.  Frame 0 is the pile
before the first avalanche breaks (the end of the avalanche before it); then,
for each avalanche, the pile after its time steps ``j = 1 .. n`` (``n`` the
time steps it ran: ``duration + 1`` unless cut at ``max_steps``; the arch break
counts with step 1), all of them, or with ``every = S`` those with ``j`` a
multiple of ``S`` and always the last (the pile at the end of the avalanche,
which the next one breaks).  A frame's step is the engine's time step counter
after it, as the ``time`` of the run file's records.  The time steps' events
(:class:`StepEvents`) are never thinned.  A replay file holds the frames, their
steps and the events; :func:`frame_columns` rebuilds the rest of what a frame
keeps (its avalanche, ``rho`` and the grains out so far) from them, and
:func:`arch_of` the arches (:func:`granclog.runner.replay.read_replay`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from granclog.store.replay import EVENT_LISTS

if TYPE_CHECKING:
    from granclog.config import Config

__all__ = ["EVENT_LISTS", "periodic_distance", "ReplayedAvalanche", "StepEvents", "Replay", "FrameBuilder", "arch_of",
           "frame_columns"]


def arch_of(positions: np.ndarray, cfg) -> np.ndarray | None:
    """The arch over the hole of the pile ``positions`` in the bin of ``cfg``
    (:func:`granclog.engine.arch.find_arch`): its grains, None without one."""
    from granclog.engine.arch import find_arch

    p = cfg.engine_params()
    return find_arch(positions, float(cfg.bin.Lx), float(cfg.grains.radius), float(cfg.hole.R),
                     float(cfg.dynamics.epsilon), cfg.hole.edge, fixed=p.fixed_grains(), eta=p.shortest_move(),
                     walls=p.walls)



def periodic_distance(a: np.ndarray, b: np.ndarray, Lx: float) -> np.ndarray:
    """``(N,)`` distances from the centres ``b`` to ``a`` (``(N, 2)`` each), minimum image
    in x (a bin of width ``Lx``); the replay's and the export's displacements."""
    from granclog.engine.space_np import min_image

    dx = min_image(a[:, 0] - b[:, 0], Lx)
    return np.hypot(dx, a[:, 1] - b[:, 1])

@dataclass
class ReplayedAvalanche:
    """One traced avalanche of a :class:`Replay`.

    Attributes
    ----------
    step : int
        The avalanche (the run file's step clock).
    record : AvalancheRecord
        Its record, equal to the run file's.
    foot : int
        The grain deleted at the arch break.
    foot_xy : ndarray
        ``(2,)`` that grain's centre before the break.
    first, last : int
        The frames of the pile before its break and at its end.
    arch_before, arch_after : ndarray or None
        The grains of the arch over the hole before the break and at the end
        (:func:`arch_of` of the frames ``first`` and ``last``), None without one.
    """

    step: int
    record: object
    foot: int
    foot_xy: np.ndarray
    first: int
    last: int
    arch_before: np.ndarray | None
    arch_after: np.ndarray | None


@dataclass
class StepEvents:
    """What happened in every time step of the traced avalanches (frames thinned or not).

    A :class:`FrameBuilder` appends to lists (:meth:`add`); a :class:`Replay`
    holds them as arrays (:meth:`arrays`).

    Attributes
    ----------
    steps : ndarray
        ``(T,)`` int64: the time step counter after each time step.
    avalanche : ndarray
        ``(T,)`` int64: the avalanche it belongs to.
    rho : ndarray
        ``(T,)`` int64: grains out of the bin so far in that avalanche.
    lists : dict
        :data:`EVENT_LISTS` name -> ``(grains, counts)``: the grains of every
        time step, concatenated, and ``(T,)`` how many each holds: ``moved``
        the grains that moved within the bin, ``left`` those that left it (one
        entry per exit: a grain that fell straight through again while
        re-deposited is there twice), ``redeposited`` those deposited again;
        the foot deleted at the break is in ``left`` and ``redeposited`` of
        the first time step.
    """

    steps: list = field(default_factory=list)
    avalanche: list = field(default_factory=list)
    rho: list = field(default_factory=list)
    lists: dict = field(default_factory=lambda: {n: [] for n in EVENT_LISTS})

    def add(self, step: int, avalanche: int, rho: int, **grains) -> None:
        """Append one time step: its counter, avalanche, rho so far and event lists."""
        self.steps.append(step)
        self.avalanche.append(avalanche)
        self.rho.append(rho)
        for name in EVENT_LISTS:
            self.lists[name].append(np.asarray(grains[name], np.int64))

    def arrays(self) -> "StepEvents":
        """The same as arrays (``lists`` as ``(grains, counts)``)."""
        lists = {n: (np.concatenate(v) if v else np.zeros(0, np.int64),
                     np.array([len(x) for x in v], np.int64)) for n, v in self.lists.items()}
        return StepEvents(np.array(self.steps, np.int64), np.array(self.avalanche, np.int64),
                          np.array(self.rho, np.int64), lists)


@dataclass
class Replay:
    """The traced avalanches of a run file, frame by frame (see the module docstring).

    Attributes
    ----------
    source : Path
        The run file.
    cfg : granclog.config.Config
        Its config.
    start : int
        The snapshot the replay started from (the end of avalanche ``start``);
        -1 when it started from the deposit (no snapshot preceded it).
    every : int
        The frames kept (every ``every``-th time step and each avalanche's last).
    avalanches : list of ReplayedAvalanche
        The traced avalanches, in order.
    frames : ndarray
        ``(F, N, 2)`` the pile of every frame.
    frame_steps : ndarray
        ``(F,)`` int64: the time step counter of each frame.
    frame_avalanche : ndarray
        ``(F,)`` int64: the avalanche a frame belongs to (frame 0: the first,
        before its break; an avalanche's last frame: that avalanche).
    frame_rho : ndarray
        ``(F,)`` int64: grains out of the bin so far in the frame's avalanche.
    frame_out : ndarray
        ``(F, N)`` bool: the grains that left (and were re-deposited) so far
        in the frame's avalanche.
    events : StepEvents
        Every time step, as arrays.
    """

    source: Path
    cfg: Config
    start: int
    every: int
    avalanches: list
    frames: np.ndarray
    frame_steps: np.ndarray
    frame_avalanche: np.ndarray
    frame_rho: np.ndarray
    frame_out: np.ndarray
    events: StepEvents

    def avalanche_of(self, frame: int) -> ReplayedAvalanche:
        """The traced avalanche that ``frame`` belongs to."""
        step = int(self.frame_avalanche[frame])
        return next(a for a in self.avalanches if a.step == step)

    def displacement(self, frame: int, avalanche: ReplayedAvalanche | None = None) -> np.ndarray:
        """``(N,)`` distance of every grain from where it was when the frame's avalanche
        began (minimum image in x); NaN for the grains that left in it so far.

        ``avalanche`` (default :meth:`avalanche_of`) is the avalanche to measure
        from, the one ``frame`` belongs to or the one it is the first frame of
        (the pile before its break, where nothing has moved or left yet).
        """
        a = self.avalanche_of(frame) if avalanche is None else avalanche
        d = periodic_distance(self.frames[frame], self.frames[a.first], float(self.cfg.bin.Lx))
        if frame != a.first:
            d[self.frame_out[frame]] = np.nan
        return d

    def speed(self, frame: int, avalanche: ReplayedAvalanche | None = None) -> np.ndarray:
        """``(N,)`` distance moved since the frame before, per time step (0 in the first
        frame of ``avalanche``, default :meth:`avalanche_of`: frame 0); NaN for the
        grains that left in the frame's avalanche so far."""
        a = self.avalanche_of(frame) if avalanche is None else avalanche
        if frame == a.first:
            return np.zeros(self.frames.shape[1])
        d = periodic_distance(self.frames[frame], self.frames[frame - 1], float(self.cfg.bin.Lx))
        d /= float(self.frame_steps[frame] - self.frame_steps[frame - 1])
        d[self.frame_out[frame]] = np.nan
        return d



class FrameBuilder:
    """Builds the frames of a replay from the traces of its avalanches (module docstring).

    Parameters
    ----------
    positions : ndarray
        ``(N, 2)`` the pile before the first avalanche (copied).
    every : int
        Keep every ``every``-th time step as a frame (and each avalanche's last).

    Attributes
    ----------
    pos : ndarray
        ``(N, 2)`` the pile after the time steps added so far.
    """

    def __init__(self, positions: np.ndarray, every: int):
        self.pos = np.array(positions, dtype=np.float64)
        self.every = every
        self.frames, self.steps, self.owner, self.rho, self.out = [], [], [], [], []
        self.events = StepEvents()
        self.traced: list[ReplayedAvalanche] = []
        self.arch = None

    def _keep(self, step: int, avalanche: int, rho: int, out: np.ndarray) -> None:
        self.frames.append(self.pos.copy())
        self.steps.append(step)
        self.owner.append(avalanche)
        self.rho.append(rho)
        self.out.append(out.copy())

    def avalanche(self, step: int, rec, trace, t0: int, n: int, cfg) -> None:
        """Add the frames and time steps of one avalanche.

        Parameters
        ----------
        step : int
            The avalanche.
        rec : AvalancheRecord
            Its record.
        trace : granclog.engine.Trace
            Its trace.
        t0 : int
            The engine's time step counter before it.
        n : int
            The time steps it ran.
        cfg : granclog.config.Config
            The run's config (for the arch over the hole).
        """
        out = np.zeros(len(self.pos), bool)
        if not self.frames:
            self.arch = arch_of(self.pos, cfg)
            self._keep(t0, step, 0, out)
        grain, kind, xy = trace.grain, trace.kind, trace.xy
        leave = kind == trace.LEAVE
        foot = int(np.flatnonzero(leave & (trace.step == 0))[0])
        first, arch_before, rho, lo = len(self.frames) - 1, self.arch, 0, 0
        bounds = np.searchsorted(trace.step, np.arange(1, n + 1), side="right")
        for j, hi in enumerate(bounds, start=1):
            g, k = grain[lo:hi], kind[lo:hi]
            placed = np.flatnonzero(k != trace.LEAVE)[::-1]      # the last placement of a grain wins
            _, once = np.unique(g[placed], return_index=True)
            self.pos[g[placed[once]]] = xy[lo:hi][placed[once]]
            gone = g[leave[lo:hi]]
            rho += len(gone)
            out[gone] = True
            self.events.add(t0 + j, step, rho, moved=g[k == trace.MOVE], left=gone,
                            redeposited=g[k == trace.REDEPOSIT])
            if j % self.every == 0 or j == n:
                self._keep(t0 + j, step, rho, out)
            lo = hi
        self.arch = arch_of(self.pos, cfg)
        self.traced.append(ReplayedAvalanche(step, rec, int(grain[foot]), xy[foot].copy(), first,
                                             len(self.frames) - 1, arch_before, self.arch))

    def result(self, source: Path, cfg, start: int) -> Replay:
        """The :class:`Replay` of the avalanches added (``start``: the snapshot it began at,
        -1 for the deposit)."""
        return Replay(source=Path(source), cfg=cfg, start=start, every=self.every,
                      avalanches=self.traced, frames=np.stack(self.frames),
                      frame_steps=np.array(self.steps, np.int64),
                      frame_avalanche=np.array(self.owner, np.int64),
                      frame_rho=np.array(self.rho, np.int64), frame_out=np.stack(self.out),
                      events=self.events.arrays())


def frame_columns(frame_steps: np.ndarray, events: StepEvents, n_grains: int):
    """What a :class:`FrameBuilder` keeps of every frame besides the pile, rebuilt from
    the frames' steps and the (unthinned) events of every time step.

    Parameters
    ----------
    frame_steps : ndarray
        ``(F,)`` the time step counter of each frame (:attr:`Replay.frame_steps`).
    events : StepEvents
        Every time step, as arrays (:attr:`Replay.events`).
    n_grains : int
        N.

    Returns
    -------
    frame_avalanche, frame_rho, frame_out : ndarray
        As the attributes of :class:`Replay`: frame 0 belongs to the avalanche
        of the first time step, before its break (``rho`` 0, no grain out);
        every other frame to the avalanche of the time step it follows.

    Raises
    ------
    ValueError
        A frame after frame 0 that follows no time step of ``events``.
    """
    steps, left = np.asarray(frame_steps, np.int64), events.lists["left"]
    at = np.searchsorted(events.steps, steps[1:])
    if not (at < len(events.steps)).all() or not np.array_equal(events.steps[at], steps[1:]):
        raise ValueError("a frame follows no time step of the events")
    owner, rho = np.empty(len(steps), np.int64), np.zeros(len(steps), np.int64)
    owner[0], owner[1:], rho[1:] = events.avalanche[0], events.avalanche[at], events.rho[at]
    out, now = np.zeros((len(steps), n_grains), bool), np.zeros(n_grains, bool)
    ends = np.cumsum(left[1])
    frame = 1
    for i, hi in enumerate(ends):
        if i == 0 or events.avalanche[i] != events.avalanche[i - 1]:
            now[:] = False
        now[left[0][hi - left[1][i]:hi]] = True
        while frame < len(steps) and at[frame - 1] == i:
            out[frame] = now
            frame += 1
    return owner, rho, out
