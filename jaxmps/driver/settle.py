"""A start at the scheme's own rest state, for water that is at rest when the run begins.

A lattice of fluid particles is not at rest in the discrete equations: the support of the
second row is cut by the surface (n_i < n0 there), and the compressibility term of the PPE
wants the fluid compressed by p/K. The first step from the lattice answers both, and its
pressure field lies a tenth of rho g h below hydrostatic for that one step
(docs/decisions.md, "A tank at rest starts from the scheme's own rest state").

`rest_state` removes that transient at its root: it repeats the first step from rest,

    x^{k+1} = x^k + dt^2 (g - grad p^{k+1} / rho) + shift,    u = 0 after every step,

i.e. each step of the scheme started again at rest and at the same time. Its fixed point is
the configuration from which one step of the scheme leaves the water at rest: the discrete
hydrostatic equilibrium. The particles move by 0.015 l0 at most (the top corners by the
walls); the interior pressure of the first step then lies within ~1e-3 rho g h of
hydrostatic (the same entry).

The rest state belongs to the scene's Params (dt, gamma, ...): a run with others (a sweep, a
calibration) starts from it as from any initial state, and no gradient flows through it.
"""

from __future__ import annotations

import functools
import warnings

import jax
import jax.numpy as jnp
import numpy as np

from jaxmps.core import step, timestep
from jaxmps.core.config import Config
from jaxmps.core.flags import CAPACITY, FATAL, Flag, describe
from jaxmps.core.state import Params, State


@functools.partial(jax.jit, static_argnums=(0, 3))
def rest_state(
    config: Config, params: Params, state: State, steps: int
) -> tuple[State, jnp.ndarray]:
    """`steps` relaxation steps of `state` towards the scheme's rest state (module
    docstring): (settled state, its velocity zero and its time and step those of `state`,
    its pressure that of the last step; the error flags OR-ed over the steps)."""

    def relax(_, carried):
        s, flags = carried
        moved, diag = step.step(config, params, s)
        return s.replace(position=moved.position, pressure=moved.pressure), flags | diag.flags

    at_rest = state.replace(velocity=jnp.zeros_like(state.velocity))
    return jax.lax.fori_loop(0, steps, relax, (at_rest, jnp.int32(0)))


def check_steps(steps) -> int:
    """The number of relaxation steps: a whole number >= 0 (0 keeps the lattice)."""
    if not isinstance(steps, (int, np.integer)) or isinstance(steps, bool) or steps < 0:
        raise ValueError(
            f"settle must be a whole number of relaxation steps >= 0 (0 keeps the lattice), "
            f"got {steps!r}"
        )
    return int(steps)


def settled(config: Config, params: Params, state: State, steps: int, u_ref: float) -> State:
    """`rest_state` on the host's side. Refuses, with a ValueError that says what to change,
    a dt past the Courant or viscous limit of the scene's u_ref (as `simulate` would) and a
    relaxation that overflowed a capacity or raised a fatal flag; warns when a pressure solve
    missed its tolerance."""
    steps = check_steps(steps)
    if steps == 0:
        return state
    timestep.check_time_step(config, params, u_ref)
    rest, flags = rest_state(config, params, state, steps)
    flags = int(flags)
    if flags & (FATAL | CAPACITY):
        raise ValueError(
            f"settling the water at rest ({steps} steps) failed: "
            f"{'; '.join(describe(flags & (FATAL | CAPACITY)))}; pass settle=0 to start from "
            "the lattice, or a smaller dt"
        )
    if flags & Flag.CG_NOT_CONVERGED:
        warnings.warn(
            "a pressure solve of the settling steps missed its tolerance; raise cg_maxiter",
            stacklevel=3,
        )
    return rest
