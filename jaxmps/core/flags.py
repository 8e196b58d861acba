"""The error flags of a step: one bit per condition, OR-ed over the step's stages and
over the steps of a chunk (`Diagnostics.flags`), so that the host driver sees in one integer
what went wrong and where it can help.

Capacity overflows (`CAPACITY`) are never silent: the driver grows the capacity and runs the
chunk again. `FATAL` conditions stop a run with the cause and the fix (`ADVICE`).
`CG_NOT_CONVERGED` is reported once as a warning.
"""

from __future__ import annotations

import enum


class Flag(enum.IntFlag):
    CELL_OVERFLOW = 1  # a row range of the search stencil held more than row_capacity
    NEIGHBOR_OVERFLOW = 2  # a particle had more than max_neighbors neighbours
    OUT_OF_DOMAIN = 4  # more fluid than Config.escape_limit (or a wall particle) left the grid
    NONFINITE = 8  # NaN or inf in a position, velocity or pressure
    SKIN_EXCEEDED = 16  # a particle moved more than skin/2 before the table was refreshed
    CG_NOT_CONVERGED = 32  # the PPE residual stayed above 10 x its tolerance
    PPE_OVERFLOW = 64  # a PPE row had more couplings than ppe_neighbors
    NEAR_OVERFLOW = 128  # a near-table row had more neighbours than near_neighbors


CAPACITY = Flag.CELL_OVERFLOW | Flag.NEIGHBOR_OVERFLOW | Flag.PPE_OVERFLOW | Flag.NEAR_OVERFLOW
FATAL = Flag.OUT_OF_DOMAIN | Flag.NONFINITE | Flag.SKIN_EXCEEDED

DESCRIPTION = {
    Flag.CELL_OVERFLOW: "cell row capacity overflow",
    Flag.NEIGHBOR_OVERFLOW: "neighbour capacity (K) overflow",
    Flag.OUT_OF_DOMAIN: "more particles left the domain than escape_limit allows",
    Flag.NONFINITE: "non-finite (NaN/inf) position, velocity or pressure",
    Flag.SKIN_EXCEEDED: "a particle moved more than skin/2 within one step",
    Flag.CG_NOT_CONVERGED: "the pressure solve did not reach its tolerance",
    Flag.PPE_OVERFLOW: "PPE row capacity (ppe_neighbors) overflow",
    Flag.NEAR_OVERFLOW: "near table capacity (near_neighbors) overflow",
}

ADVICE = {
    Flag.OUT_OF_DOMAIN: "the fluid escapes the tank: reduce dt, enable collisions, raise the "
    "tank walls / domain headroom, or raise escape_limit (the fraction of the fluid that may "
    "leave and be parked)",
    Flag.NONFINITE: "the solution blew up: reduce dt, use gamma < 1, or enable collisions",
    Flag.SKIN_EXCEEDED: "reduce dt (or raise Config.skin) so that u_max dt < skin l0 / 2",
}


def describe(flags: int) -> list[str]:
    """What each set bit of `flags` means, in bit order."""
    return [text for bit, text in DESCRIPTION.items() if flags & bit]
