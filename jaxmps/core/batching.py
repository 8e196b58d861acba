"""A conditional that stays a conditional when an ensemble batches the step.

Under `jax.vmap` a `lax.cond` whose predicate differs between members becomes a select: both
branches run for every member at every step. The step has two branches that are expensive and
rarely taken (the neighbour search once particles have moved skin/2, the multigrid build), so a
vmapped step would search on every step. `cond` here, inside `members()` (the forward program
of `driver.ensemble`), runs the taken branch for the whole batch when any member takes it and
keeps, for each member, the branch its own predicate picks: every member's values are those of
its run alone, and the search costs as much as the members' most frequent need.

Outside `members()` it is `lax.cond`. Inside it the batching rule is a
`jax.custom_batching.custom_vmap`, which does not support reverse mode: the differentiable
ensemble (`driver.ensemble.rollout_members`) traces the step outside `members()`.
"""

from __future__ import annotations

import contextlib
import contextvars
from collections.abc import Callable, Iterator

import jax
import jax.numpy as jnp

_SHARED = contextvars.ContextVar("jaxmps_shared_branches", default=False)


@contextlib.contextmanager
def members() -> Iterator[None]:
    """Trace the step for a batch of members: `cond` runs a branch once for all of them."""
    token = _SHARED.set(True)
    try:
        yield
    finally:
        _SHARED.reset(token)


def sharing() -> bool:
    """Whether the step is being traced inside `members()`."""
    return _SHARED.get()


def cond(pred, true_fun: Callable, false_fun: Callable, *operands):
    """`lax.cond(pred, true_fun, false_fun, *operands)`; under `members()` and a batched pred,
    true_fun runs (for the whole batch) only when some member's pred holds. The branches must
    take every traced value they use as an operand (no closure over traced arrays)."""
    if not _SHARED.get():
        return jax.lax.cond(pred, true_fun, false_fun, *operands)

    @jax.custom_batching.custom_vmap
    def shared(p, *ops):
        return jax.lax.cond(p, true_fun, false_fun, *ops)

    @shared.def_vmap
    def rule(axis_size, in_batched, p, *ops):
        p_batched, *ops_batched = in_batched
        ops = jax.tree_util.tree_map(
            lambda a, b: a if b else jnp.broadcast_to(a, (axis_size, *jnp.shape(a))),
            tuple(ops),
            tuple(ops_batched),
        )
        if not p_batched:
            out = jax.lax.cond(p, jax.vmap(true_fun), jax.vmap(false_fun), *ops)
        else:

            def some():
                yes, no = jax.vmap(true_fun)(*ops), jax.vmap(false_fun)(*ops)
                return jax.tree_util.tree_map(
                    lambda a, b: jnp.where(jnp.reshape(p, (-1,) + (1,) * (a.ndim - 1)), a, b),
                    yes,
                    no,
                )

            out = jax.lax.cond(jnp.any(p), some, lambda: jax.vmap(false_fun)(*ops))
        return out, jax.tree_util.tree_map(lambda _: True, out)

    return shared(pred, *operands)
