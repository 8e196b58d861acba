"""Control over what XLA:CPU recomputes: arrays computed once into memory.

XLA fuses an elementwise producer into each of its consumers, and when a large array has
several consumer fusions it may recompute the array inside each of them. For the PPE weights
that meant the Neumann weights, their scaling and an (n, K) -> (K, n) transpose evaluated
again in every fusion of the multigrid build (session 6, the optimised HLO of the 5k step).
`jax.lax.optimization_barrier` does not prevent it on CPU: the barrier is removed before
fusion. The output of a `lax.cond` is always written to memory, so `materialised` passes the
arrays through one whose taken branch is the identity.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def materialised(*arrays: jnp.ndarray) -> tuple[jnp.ndarray, ...]:
    """The arrays unchanged, each computed once into memory.

    They pass through a `lax.cond` on p == p, p the first element of the first array: the
    taken branch returns them as they are; the other, taken only when p is NaN, returns
    a + p for the float arrays (all NaN, as a NaN there would make them anyway) and the
    integer arrays as they are. The branches differ, so the
    compiler keeps the conditional, and a conditional's outputs are always buffers.
    Differentiable like any `lax.cond`; under vmap it becomes a select (no fusion boundary,
    same values)."""
    probe = arrays[0].ravel()[0]

    def poisoned():  # NaN for the float arrays; integer arrays cannot carry it and pass as they are
        return tuple(a + probe if jnp.issubdtype(a.dtype, jnp.floating) else a for a in arrays)

    return jax.lax.cond(probe == probe, lambda: arrays, poisoned)
