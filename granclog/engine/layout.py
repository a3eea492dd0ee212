"""The layout of the engine's arrays and the kernels' status codes.

Kernels report trouble by returning one of these codes; none raises, prints or
does IO. The counters, work rows, record slots and measurement flags below are
the only way to index the int arrays that travel between the kernels.
"""

OK = 0
ERR_COLLISION = 1     # two centres in one grid cell: an overlap beyond epsilon
ERR_OVERFLOW = 2      # the pile grows past Ly
ERR_NO_FOOT = 3       # no grain to delete on either side of the hole
ERR_DEPOSIT = 4       # a deposited grain did not come to rest / never stayed in the bin
ERR_NAN = 5
ERR_TRACE_FULL = 6    # a traced avalanche filled its trace buffer: rerun it with a larger one

ERROR_TEXT = {
    ERR_COLLISION: "two grain centres in one grid cell (overlap beyond epsilon)",
    ERR_OVERFLOW: "the pile grows past the top of the bin (Ly too small)",
    ERR_NO_FOOT: "no grain rests beside the hole on either side: cannot break an arch",
    ERR_DEPOSIT: "a deposited grain found no resting place",
    ERR_NAN: "a grain position became NaN",
    ERR_TRACE_FULL: "the trace buffer of a traced avalanche is full",
}

DEP_OK = 0
DEP_LEFT = 1

# counters
C_STEP, C_DEPOSITS, C_AVALANCHES, C_OUTFLOW, C_NEXT, C_VISITS, C_MOVES, NCOUNTERS = range(8)
# rows of the int work array
W_QNEXT, W_INQ, W_NEXT, W_INNEXT, W_STAMP, W_MOVED, W_LEFT, NWORK = range(8)
# per-avalanche record
R_RHO, R_DURATION, R_MOVES, R_MOVED, R_FOOT, R_TRUNC, NREC = range(7)
# measurement flags
M_DISP, M_MOVED_SINCE, NMFLAGS = range(3)
# the trace of an avalanche: columns of its int rows, and the kinds of entry
TR_STEP, TR_GRAIN, TR_KIND, NTRACE = range(4)
TR_MOVE, TR_LEAVE, TR_REDEPOSIT = range(3)
# the work tally (engine.tally), int slots: visits by outcome (T_VISITS + geometry.ST_*, 5
# slots), fall and roll moves by length bin (T_MOVE_LEN + tally.length_bin, 5 slots), and the
# scratch of the current time step: the avalanche's moves before it
T_VISITS, T_MOVE_LEN, T_STEP_MOVES0, NTALLY = 0, 5, 10, 11
# float slots: the longest fall or roll of the current time step
TX_STEP_LONGEST, NTALLYX = range(2)
