"""The trace of one avalanche: every move, exit and re-deposit, in the kernel's order."""
import numpy as np

from . import layout


class Trace:
    """The moves of one avalanche, in the order the kernel made them.

    Pass one to :meth:`Engine.avalanche`, which fills it: entry ``k`` is
    ``(step[k], grain[k], kind[k], xy[k])``, where ``step`` is the time step
    index within the avalanche (0: the arch break, when the foot is deleted and
    re-deposited; 1, 2, ...: the time steps), ``kind`` one of :attr:`MOVE`
    (``xy`` the new centre), :attr:`LEAVE` (the grain left the bin: ``xy`` its
    last centre in it, NaN when it fell straight through the hole while being
    re-deposited) or :attr:`REDEPOSIT` (``xy`` where it came to rest; it
    follows the grain's exits at once).  The grain's state after the
    avalanche is therefore its last MOVE or REDEPOSIT.

    Parameters
    ----------
    capacity : int, optional
        Entries of the first buffer (default 4096).  A buffer that fills
        up is replaced by one twice as large and the avalanche is rerun from
        the engine's state before it (the same avalanche: the model is
        deterministic); :attr:`reruns` counts how often that happened.

    Attributes
    ----------
    MOVE, LEAVE, REDEPOSIT : int
        The kinds of entry.
    capacity : int
        Entries the buffer holds.
    reruns : int
        Reruns of the last traced avalanche on a full buffer.

    Raises
    ------
    ValueError
        ``capacity < 1``.
    """

    MOVE, LEAVE, REDEPOSIT = layout.TR_MOVE, layout.TR_LEAVE, layout.TR_REDEPOSIT

    def __init__(self, capacity: int = 4096):
        if int(capacity) < 1:
            raise ValueError(f"a trace needs a capacity of at least 1, got {capacity}")
        self.reruns = 0
        self._alloc(int(capacity))

    def _alloc(self, capacity: int) -> None:
        self._int = np.zeros((capacity, layout.NTRACE), dtype=np.int64)
        self._xy = np.zeros((capacity, 2))
        self._n = np.zeros(1, dtype=np.int64)

    @property
    def capacity(self) -> int:
        """Entries the buffer holds."""
        return len(self._int)

    def __len__(self) -> int:
        return int(self._n[0])

    @property
    def step(self) -> np.ndarray:
        """``(n,)`` int64: the time step index within the avalanche of each entry."""
        return self._int[:len(self), layout.TR_STEP]

    @property
    def grain(self) -> np.ndarray:
        """``(n,)`` int64: the grain of each entry."""
        return self._int[:len(self), layout.TR_GRAIN]

    @property
    def kind(self) -> np.ndarray:
        """``(n,)`` int64: :attr:`MOVE`, :attr:`LEAVE` or :attr:`REDEPOSIT`."""
        return self._int[:len(self), layout.TR_KIND]

    @property
    def xy(self) -> np.ndarray:
        """``(n, 2)`` float64: the centre of each entry (see the class docstring)."""
        return self._xy[:len(self)]

    def _buffers(self) -> tuple:
        """The kernel's trace tuple: (int rows, centres, entry count)."""
        return self._int, self._xy, self._n


#: the trace buffers of an untraced avalanche (capacity 0: the kernel traces nothing)
NO_TRACE = (np.zeros((0, layout.NTRACE), dtype=np.int64), np.zeros((0, 2)), np.zeros(1, dtype=np.int64))
