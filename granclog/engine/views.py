"""What an engine shows of its bin, read-only: the pile, the counters, the
histograms, the feet, the invariants, the grid and the work tally.

``EngineViews`` is a base of :class:`granclog.engine.Engine`, on whose arrays
it reads; the measured views (contact angles, the surface profile: the
engine's :mod:`.contacts` and :mod:`.configuration`) are in ``core``.
"""
from __future__ import annotations

import numpy as np

from . import displacements, feet, grid, layout
from . import kparams as kp
from .tally import tally_dict


class EngineViews:
    """The read-only views of :class:`~granclog.engine.Engine` (and its work tally)."""

    @property
    def positions(self) -> np.ndarray:
        """Centres of the deposited grains, ``(n_deposited, 2)`` float64.

        A view of the engine's own array (copy it to keep it); x in
        ``[0, Lx)``, y > 0.
        """
        return self._pos[:self.n_deposited]

    @property
    def moved_since(self) -> np.ndarray:
        """``(N,)`` bool (a copy): the grains that moved, left or were deleted
        since :meth:`begin_measurement` (all False before it)."""
        return self._moved_since.astype(bool)

    @property
    def counters(self) -> dict:
        """The engine's global counters, as a new dict of ints.

        Returns
        -------
        dict
            ``step`` (time steps run, over all avalanches), ``deposits``
            (BDRM deposits, re-deposits included), ``avalanches`` (the
            opening flow included), ``outflow`` (grains that left, in all),
            ``visits`` (grain updates evaluated) and ``moves`` (moves made).
        """
        c = self._counters
        return {"step": int(c[layout.C_STEP]), "deposits": int(c[layout.C_DEPOSITS]),
                "avalanches": int(c[layout.C_AVALANCHES]), "outflow": int(c[layout.C_OUTFLOW]),
                "visits": int(c[layout.C_VISITS]), "moves": int(c[layout.C_MOVES])}

    def histograms(self) -> dict:
        """The measurement histograms accumulated since :meth:`begin_measurement`.

        Returns
        -------
        dict of str to ndarray
            Copies: ``disp_edges`` (float64, the log-spaced bin edges from
            1e-15 to 1e3, 10 per decade); ``disp_s``, ``disp_x``, ``disp_y``
            (int64 counts of ``|Delta s|``, ``|Delta x|``, ``|Delta y|`` of
            the grains that moved and stayed in the bin, one entry per grain
            and avalanche, out-of-range values in the end bins); ``disp_zero``
            (int64 (3,), the zero displacements of each kind, grains that did
            not move included); ``angles`` (int64, the summed steady-state
            contact-angle counts) and ``angles_samples`` (int64, how many
            samples that sum holds).
        """
        return {"disp_edges": displacements.disp_edges(), "disp_s": self._hist[0].copy(),
                "disp_x": self._hist[1].copy(), "disp_y": self._hist[2].copy(),
                "disp_zero": self._hzero.copy(), "angles": self._angles.copy(),
                "angles_samples": np.int64(self.angles_samples)}

    def feet(self):
        """The feet of the current arch, as ``feet.find_feet`` finds them.

        Returns
        -------
        (int, int)
            Indices of the left and right foot, -1 where a side has none.
        """
        return tuple(int(v) for v in feet.find_feet(self._pos, self._cells, self.fp, self.ip))

    def violation(self, brute_force: bool = False) -> str | None:
        """The first broken invariant of the resting pile (:mod:`granclog.engine.invariants`).

        Parameters
        ----------
        brute_force : bool
            When the grid check passes, also run the all-pairs check
            (:func:`granclog.engine.invariants.brute_force`).

        Returns
        -------
        str or None
            A sentence naming the avalanche, the grain and its position and
            what is wrong; None when every invariant holds.
        """
        from . import invariants as inv

        p = self.params
        bj = np.empty(grid.NBUF, dtype=np.int64)
        st, i = inv.check_grains(self._pos, self._cells, self.fp, self.ip, bj, np.empty(bj.size),
                                 np.empty(bj.size))
        if st == inv.OK and brute_force:
            st, i = inv.brute_force(self.positions, p.Lx, p.radius, float(self.fp[kp.HOLE_R]), p.edge,
                                    p.epsilon, float(self.fp[kp.ETA]))
        if st == inv.OK:
            return None
        x, y = (float(v) for v in self._pos[i])
        return (f"after avalanche {int(self._counters[layout.C_AVALANCHES]) - 1}: grain {i} at "
                f"({x!r}, {y!r}) {inv.TEXT[st]}")

    def grid_info(self) -> dict:
        """The engine's cell grid and tolerances.

        Returns
        -------
        dict
            ``ncx``, ``ncy`` (cell columns and rows), ``cell`` (cell side),
            ``stencil`` (stencil half-width k), ``reach`` and ``eta`` (the
            shortest move made).
        """
        return {"ncx": int(self.ip[kp.NCX]), "ncy": int(self.ip[kp.NCY]),
                "cell": float(self.fp[kp.CELL]), "stencil": int(self.ip[kp.K]),
                "reach": float(self.fp[kp.REACH]), "eta": float(self.fp[kp.ETA])}

    def left_grains(self) -> np.ndarray:
        """The grains that left in the last avalanche (or the opening flow) and were re-deposited.

        Returns
        -------
        ndarray of int64
            Their indices, sorted, each once (a grain keeps its index when it
            is re-deposited; the deleted foot is one of them).  Empty before
            this object ran an avalanche (also after :meth:`from_state`).

        Notes
        -----
        Read from the kernel's work rows, no kernel call: a grain ``g`` among
        the avalanche's touched grains ``W_MOVED[:rec[R_MOVED]]`` left in it
        when ``W_LEFT[g]`` holds the avalanche's index.
        """
        av = int(self._counters[layout.C_AVALANCHES]) - 1
        touched = self._work[layout.W_MOVED, :int(self._rec[layout.R_MOVED])]
        return np.sort(touched[self._work[layout.W_LEFT, touched] == av])

    def tally(self) -> dict:
        """Where the work went: the kernel's visits by outcome and moves by length.

        Counted since the engine was built or since :meth:`reset_tally` (an
        engine made by :meth:`from_state` starts at zero); kept by the kernel
        at the cost of an increment per visit and a length per fall or roll,
        never stored in a state or a run file.

        Returns
        -------
        dict
            ``visits``: dict from outcome to count, the result of each visited
            grain's move rule (``geometry.ST_*``): ``rest``, ``blocked``,
            ``fall``, ``roll``, ``leave``. Over the same avalanches they sum to
            the growth of ``counters["visits"]``, and ``fall + roll + leave`` to
            that of ``counters["moves"]``. ``moves_by_length``: list of 5 ints,
            the falls and rolls (not the exits) by the length of the move (the
            distance from the old to the new centre, minimum image in x, in
            grid units) in the bins ``< 1e-9``, ``[1e-9, 1e-6)``, ``[1e-6,
            1e-4)``, ``[1e-4, 1e-2)``, ``>= 1e-2``; they sum to ``fall +
            roll``. ``length_edges``: the four bin edges.
        """
        return tally_dict(self._tally)

    def reset_tally(self) -> None:
        """Zero the work tally (:meth:`tally`)."""
        self._tally[:] = 0
