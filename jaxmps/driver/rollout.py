"""Pure, jit-compiled rollouts: a `lax.scan` of the step over a fixed number of steps."""

from __future__ import annotations

import functools

import jax
import numpy as np

from jaxmps.core.config import Config
from jaxmps.core.state import Params, State
from jaxmps.core.step import Carry, Diagnostics, first_carry, rollout_steps, scan_steps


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
    first = (state, first_carry(config, state))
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
