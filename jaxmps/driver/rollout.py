"""Pure, jit-compiled rollouts: a `lax.scan` of the step over a fixed number of steps, and the
loop of adaptive steps up to an output time (`run_until`)."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxmps.core import timestep
from jaxmps.core.config import Config
from jaxmps.core.flags import CAPACITY, FATAL
from jaxmps.core.state import Params, State
from jaxmps.core.step import (
    Carry,
    Diagnostics,
    advance_carried,
    first_carry,
    rollout_steps,
    scan_steps,
)


def _check_steps(n_steps, checkpoint, truncate) -> None:
    """n_steps a whole number >= 1; checkpoint and truncate, when given, whole numbers >= 1
    that divide it."""

    def whole(v) -> bool:
        return isinstance(v, (int, np.integer)) and not isinstance(v, bool)

    if not whole(n_steps) or n_steps < 1:
        raise ValueError(f"n_steps must be an int >= 1, got {n_steps!r}")
    for name, k in (("checkpoint", checkpoint), ("truncate", truncate)):
        if k is None:
            continue
        if not whole(k) or k < 1:
            raise ValueError(f"{name} must be an int >= 1 (steps), got {k!r}")
        if n_steps % k:
            raise ValueError(f"{name} = {k} must divide n_steps = {n_steps}")


@functools.partial(jax.jit, static_argnums=(0, 3))
def run_steps(
    config: Config, params: Params, state: State, n_steps: int
) -> tuple[State, Diagnostics]:
    """n_steps of `step` as one compiled scan (compiled once per (config, n_steps))."""
    return rollout_steps(config, params, state, n_steps)


@functools.partial(jax.jit, static_argnums=(0, 4))
def run_chunk(
    config: Config, params: Params, state: State, carry: Carry, n_steps: int
) -> tuple[State, Carry, Diagnostics]:
    """n_steps of the step from `carry` (`step.first_carry` at the start of a run): one chunk
    of a longer run, which hands the returned carry to the next chunk."""
    return scan_steps(config, params, state, carry, n_steps)


MAX_RETRIES = 16  # shortened retries of steps past the Courant limit per call, at most


@functools.partial(jax.jit, static_argnums=(0, 5))
def run_until(
    config: Config, params: Params, state: State, carry: Carry, t_end: jnp.ndarray, n_buf: int
) -> tuple[State, Carry, Diagnostics, jnp.ndarray, jnp.ndarray]:
    """Adaptive steps (Config.adaptive_dt) from `carry` until the state's time is t_end, or
    n_buf steps are taken, or a step raised a capacity or fatal flag: (state, carry,
    Diagnostics with room for n_buf steps, the number taken, the number taken again).
    Call again to go on.

    Each step divides what is left of the interval evenly, dt = left / ceil(left / dt_p)
    with dt_p the carried proposal (`timestep.next_dt`), so the last step lands on t_end
    (its time set to t_end exactly) with no sliver of a step, whose 1/dt source would spike
    the pressure; the proposal itself is carried on unshortened. A step that ends with a
    Courant number past the limit (the flow accelerated more than the proposal foresaw) is
    not kept: it is taken again from the same state with `timestep.retry_dt`, so no kept
    step exceeds the limit. A `lax.while_loop`: not reverse-differentiable (`rollout` is the
    differentiable path)."""
    t_end = jnp.asarray(t_end, state.time.dtype)
    diag_shape = jax.eval_shape(lambda: advance_carried(config, params, state, carry)[2])
    buffer = jax.tree_util.tree_map(lambda a: jnp.zeros((n_buf, *a.shape), a.dtype), diag_shape)
    stop, limit = int(CAPACITY | FATAL), config.limits.courant_limit

    def going(loop):
        s, _, _, k, flags, retries = loop
        return (k < n_buf) & (s.time < t_end) & (flags & stop == 0) & (retries < MAX_RETRIES)

    def body(loop):
        s, c, buf, k, flags, retries = loop
        left = t_end - s.time
        n = jnp.maximum(jnp.ceil(left / c.dt - 1e-6), 1)
        new, new_c, diag = advance_carried(config, params, s, c, left / n)
        new = new.replace(time=jnp.where(n == 1, t_end, new.time))
        diag = diag._replace(time=new.time)
        # a step that ended past the Courant limit is taken again, shorter (`retry_dt`)
        ok = (diag.courant <= limit) | (c.dt <= params.dt_ref * 2.0**-8)
        pick = lambda a, b: jax.tree_util.tree_map(lambda x, y: jnp.where(ok, x, y), a, b)  # noqa: E731
        again = c._replace(dt=timestep.retry_dt(config, params, diag.dt, diag.courant))
        buf = pick(jax.tree_util.tree_map(lambda b, d: b.at[k].set(d), buf, diag), buf)
        taken = ok.astype(jnp.int32)
        flags = flags | jnp.where(ok, diag.flags, 0)
        return pick(new, s), pick(new_c, again), buf, k + taken, flags, retries + 1 - taken

    zero = jnp.zeros((), jnp.int32)
    state, carry, buffer, taken, _, retried = jax.lax.while_loop(
        going, body, (state, carry, buffer, zero, zero, zero)
    )
    return state, carry, buffer, taken, retried


@functools.partial(jax.jit, static_argnums=(0, 3, 4, 5))
def run_checkpointed(
    config: Config, params: Params, state: State, n_steps: int, chunk: int, truncate: bool = False
) -> tuple[State, Diagnostics]:
    """n_steps as an outer scan over chunks of `chunk` steps whose inner scan is wrapped in
    `jax.checkpoint`: reverse mode stores one state per chunk and recomputes the chunk, so
    memory grows as n_steps/chunk + chunk states instead of n_steps (chunk ~ sqrt(n_steps)).

    truncate=True also stops the gradient of the state at every chunk boundary (truncated
    backpropagation): the gradient then holds only the effect of the parameters within each
    chunk. Not the exact gradient, but a bounded one where the exact gradient of a long
    rollout is swamped by the exponential growth of particle-scale perturbations
    (experiments/validation/gradient_length.py)."""
    if n_steps % chunk:
        raise ValueError(f"n_steps = {n_steps} is not a multiple of checkpoint = {chunk}")

    @jax.checkpoint
    def inner(carry):
        s, carried, diags = scan_steps(config, params, *carry, chunk)
        return (s, carried), diags

    def outer(carry, _):
        if truncate:
            carry = jax.tree_util.tree_map(jax.lax.stop_gradient, carry)
        return inner(carry)

    # the neighbour table and what the PPE solves leave are handed from chunk to chunk: the
    # same states as the plain rollout
    first = (state, first_carry(config, params, state))
    (final, _), diags = jax.lax.scan(outer, first, None, length=n_steps // chunk)
    return final, jax.tree_util.tree_map(lambda a: a.reshape(n_steps, *a.shape[2:]), diags)


def rollout(
    scene,
    n_steps: int,
    *,
    params: Params | None = None,
    state: State | None = None,
    checkpoint: int | None = None,
    truncate: int | None = None,
):
    """Run `n_steps` from the scene's (or the given) state: returns (final State, Diagnostics
    stacked over steps, including the probe values `diagnostics.probes` (n_steps, P)).

    Pure in params and state, so it can be differentiated (jax.grad) and vmapped.
    checkpoint=k nests the scan with jax.checkpoint on chunks of k steps (n_steps must be a
    multiple of k) to bound the memory of reverse-mode gradients. truncate=k does the same
    and also cuts the gradient's path through the state every k steps (truncated
    backpropagation, see run_checkpointed); the forward values are unchanged. No capacity
    regrowth happens
    here: check `diagnostics.flags` (`simulate` is the driver that regrows and redoes)."""
    _check_steps(n_steps, checkpoint, truncate)
    params = scene.params if params is None else params
    state = scene.state if state is None else state
    if truncate:
        if checkpoint and checkpoint != truncate:
            raise ValueError("truncate=k checkpoints every k steps; give one of the two")
        return run_checkpointed(scene.config, params, state, n_steps, truncate, True)
    if checkpoint:
        return run_checkpointed(scene.config, params, state, n_steps, checkpoint)
    return run_steps(scene.config, params, state, n_steps)
