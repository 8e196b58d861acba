"""Gradient-based calibration of parameters against measured probe histories (optax).

    result = jaxmps.calibrate(scene, {"p_left": (t_data, p_data)},
                              fit={"motion.amplitude": (0.0, 0.05), "time_offset": (-0.1, 0.1)},
                              steps=30, optimizer=optax.adam(0.05))

The loss is the mean over target probes of mean_k ((p_sim(t_k + offset) - p_k) / scale)^2,
with p_sim linearly resampled from the per-step probe history of a differentiable rollout
and scale = the target's standard deviation (so a mean offset, e.g. the hydrostatic part of
a pressure record, does not hide the signal). Bounds are enforced by reparametrisation: a
fitted value is lo + (hi - lo) sigmoid(z), and the optimizer works on z. Parameters are addressed by
paths into Params ("gamma", "shift_coefficient", "motion.amplitude", "motion.omega", ...);
"time_offset" (s) shifts the simulation against the data. Each iteration prints loss,
parameters and gradient norm; a non-finite loss or gradient stops the fit with a
CalibrationError naming the iteration (the history so far is kept on the exception).

Treated as piecewise constant by the gradient (no derivative flows through them): the
neighbour table, the free-surface mask, the p >= 0 clip where active, the collision trigger,
the shifting limiter's switch and the minimum in the pressure gradient.
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxmps.core.flags import Flag
from jaxmps.core.state import Params, get_path, with_path
from jaxmps.driver.rollout import rollout

SOFT = int(Flag.CG_NOT_CONVERGED)  # a flag that does not stop a fit


class CalibrationError(RuntimeError):
    def __init__(self, message: str, history: list[dict]):
        super().__init__(message)
        self.history = history


@dataclass
class CalibrationResult:
    params: Params  # the parameters of the iteration with the lowest loss
    values: dict  # fitted name -> value (of that iteration)
    history: list[dict] = field(default_factory=list)
    time_offset: float = 0.0


def moving_average(x: jnp.ndarray, width: int) -> jnp.ndarray:
    """Centred moving average over `width` samples, x_bar_k = mean of x over the window
    around k (shorter windows at the ends)."""
    kernel = jnp.ones(width, x.dtype)
    return jnp.convolve(x, kernel, mode="same") / jnp.convolve(jnp.ones_like(x), kernel, "same")


def simulated_at(diag, column: int, t, offset=0.0, smooth: float | None = None, dt=None):
    """The simulated history of probe `column` (optionally moving-averaged over `smooth`
    seconds) linearly interpolated at the record times t + offset."""
    history = diag.probes[:, column]
    if smooth:
        history = moving_average(history, max(1, round(smooth / float(dt))))
    return jnp.interp(t + offset, diag.time, history)


def set_values(params0: Params, values: dict) -> Params:
    """params0 with the fitted values ({path: value}; "time_offset" is not a Params field)
    set, each in the dtype of the leaf it replaces."""
    params = params0
    for k, val in values.items():
        if k != "time_offset":
            dtype = jnp.asarray(get_path(params0, k)).dtype
            params = with_path(params, k, jnp.asarray(val, dtype=dtype))
    return params


def spread_starts(k: int, i: int, lo: float, hi: float) -> np.ndarray:
    """The unit-logits of k starts of parameter i inside (lo, hi): fractions
    ((s + 1/2)/k + 0.618 i) mod 1, s = 0 .. k-1 (a rank-1 lattice over the parameters)."""
    fractions = ((np.arange(k) + 0.5) / k + 0.6180339887 * i) % 1.0
    return np.array([_to_unit(lo + (hi - lo) * f, lo, hi) for f in fractions])


def _unhealthy(loss, grad, flags, starts: int) -> np.ndarray:
    """Per start: error flags in its rollout (other than CG_NOT_CONVERGED) or a non-finite
    loss or gradient."""
    flags = np.asarray(flags).reshape(starts, -1) if starts > 1 else np.asarray(flags)[None]
    errors = np.bitwise_or.reduce(flags, axis=1) & ~SOFT != 0
    finite = np.isfinite(np.asarray(loss)).reshape(-1)
    for g in jax.tree_util.tree_leaves(grad):
        finite &= np.isfinite(np.asarray(g)).reshape(starts, -1).all(axis=1)
    return errors | ~finite


def _entry(it: int, loss, grad, values: dict, seconds: float, starts: int) -> dict:
    """A history entry: the loss, gradient norm and values of the (best) start; with several
    starts also every start's loss and values."""
    squares = sum(g**2 for g in jax.tree_util.tree_leaves(grad))
    if starts == 1:
        best, extra = None, {}
        gnorm = float(jnp.sqrt(jnp.sum(squares)))
    else:
        losses = np.asarray(loss)
        best = int(np.nanargmin(np.where(np.isfinite(losses), losses, np.inf)))
        gnorm = float(jnp.sqrt(squares[best]))
        extra = dict(
            start=best,
            losses=losses.tolist(),
            start_values={k: np.asarray(v).tolist() for k, v in values.items()},
        )
    pick = (lambda v: float(v)) if best is None else (lambda v: float(v[best]))  # noqa: E731
    return dict(
        iteration=it,
        loss=pick(loss),
        grad_norm=gnorm,
        seconds=seconds,
        **{k: pick(v) for k, v in values.items()},
        **extra,
    )


def _to_unit(value, lo, hi):
    u = np.clip((value - lo) / (hi - lo), 1e-6, 1 - 1e-6)
    return float(np.log(u / (1 - u)))


def check_target(target: dict, names: list[str]) -> None:
    """Every record names a probe of the scene and is two equal-length, finite, non-empty
    series (times [s], values), refused before any simulation."""
    if not target:
        raise ValueError("no record to fit to: give {probe name: (times, values)}")
    for name, record in target.items():
        if name not in names:
            raise ValueError(f"target {name!r} is not a probe of the scene (probes: {names})")
        try:
            t, v = (np.asarray(a, dtype=float) for a in record)
        except (TypeError, ValueError):
            raise ValueError(f"record {name!r} must be a pair (times, values) of numbers") from None
        if t.ndim != 1 or t.shape != v.shape:
            raise ValueError(
                f"record {name!r}: times and values must be 1-D of one length, got "
                f"{t.shape} and {v.shape}"
            )
        if t.size == 0:
            raise ValueError(f"record {name!r} is empty")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
            raise ValueError(f"record {name!r} holds NaN or infinite values; drop those samples")


def check_fit(fit: dict, params0: Params) -> None:
    """Every fitted key is `time_offset` or a Params path with finite bounds lo < hi."""
    if not fit:
        raise ValueError("nothing to fit: give {parameter path: (lo, hi)}")
    for key, bounds in fit.items():
        if key != "time_offset":
            try:
                get_path(params0, key)
            except AttributeError:
                raise ValueError(
                    f"unknown parameter {key!r} to fit: use time_offset or a Params path such "
                    "as gamma, shift_coefficient, nu, motion.amplitude, motion.omega"
                ) from None
        try:
            lo, hi = (float(x) for x in bounds)
        except (TypeError, ValueError):
            raise ValueError(f"bounds of {key!r} must be a pair (lo, hi), got {bounds!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise ValueError(f"bounds of {key!r} must be finite, got {(lo, hi)}")


def calibrate(
    scene,
    target: dict,
    fit: dict,
    *,
    params0: Params | None = None,
    n_steps: int | None = None,
    steps: int = 30,
    optimizer=None,
    checkpoint: int | None = None,
    truncate: int | None = None,
    smooth: float | None = None,
    progress=True,
    out: str | None = None,
    starts: int = 1,
) -> CalibrationResult:
    """Fit the parameters named in `fit` ({path: (lo, hi)}) so that the scene's probes match
    `target` ({probe name: (times [s], values)}). n_steps defaults to covering the last target
    time (plus the largest allowed offset). smooth (s): average the simulated histories over a
    window of that length before resampling (for records of lower bandwidth than the
    particle pressure, whose step-to-step noise would otherwise dominate the loss). Returns
    the fitted Params, values and history (also written to `out` as JSON when given).

    starts=K > 1: a multi-start fit whose K starts run as one ensemble (the rollout and its
    gradient vmapped over them, one compiled program): start k puts parameter i at the
    fraction ((k + 1/2)/K + 0.618 i) mod 1 of its bounds, a lattice that spreads the starts
    over every parameter; each start has its own optimizer state, and the result is the
    iteration with the lowest loss over all starts. The history's entries then hold the
    best start's values, with `losses` and `start_values` of every start."""
    params0 = scene.params if params0 is None else params0
    optimizer = optax.adam(0.05) if optimizer is None else optimizer
    names = [p.name for p in scene.config.probes]
    check_target(target, names)
    check_fit(fit, params0)
    dt = float(params0.dt)
    offset_hi = fit.get("time_offset", (0.0, 0.0))[1]
    if n_steps is None:
        t_last = max(float(np.max(t)) for t, _ in target.values()) + max(offset_hi, 0.0)
        n_steps = math.ceil(t_last / dt) + 1
        if checkpoint or truncate:
            k = truncate or checkpoint
            n_steps = math.ceil(n_steps / k) * k
    data = {k: (jnp.asarray(t), jnp.asarray(v)) for k, (t, v) in target.items()}
    scales = {k: float(np.std(np.asarray(v))) or 1.0 for k, (_, v) in target.items()}
    bounds = {k: (float(lo), float(hi)) for k, (lo, hi) in fit.items()}
    for k, (lo, hi) in bounds.items():
        if not hi > lo:
            raise ValueError(f"bounds of {k!r} must have hi > lo, got {(lo, hi)}")

    def start(k):
        return 0.5 * sum(bounds[k]) if k == "time_offset" else float(get_path(params0, k))

    if not isinstance(starts, int) or isinstance(starts, bool) or starts < 1:
        raise ValueError(f"starts must be an int >= 1, got {starts!r}")
    if starts == 1:
        z0 = {k: jnp.asarray(_to_unit(start(k), *bounds[k])) for k in bounds}
    else:
        z0 = {k: jnp.asarray(spread_starts(starts, i, *bounds[k])) for i, k in enumerate(bounds)}

    def values_of(z):
        return {k: lo + (hi - lo) * jax.nn.sigmoid(z[k]) for k, (lo, hi) in bounds.items()}

    def loss_fn(z):
        v = values_of(z)
        params = set_values(params0, v)
        _, diag = rollout(scene, n_steps, params=params, checkpoint=checkpoint, truncate=truncate)
        offset = v.get("time_offset", 0.0)
        total = 0.0
        for name, (t, y) in data.items():
            sim = simulated_at(diag, names.index(name), t, offset, smooth, dt)
            total = total + jnp.mean(((sim - y) / scales[name]) ** 2)
        return total / len(data), diag.flags

    value_and_grad = jax.value_and_grad(loss_fn, has_aux=True)
    value_and_grad = jax.jit(value_and_grad if starts == 1 else jax.vmap(value_and_grad))
    opt_state = optimizer.init(z0)
    z = z0
    history: list[dict] = []
    alive = np.ones(starts, bool)  # starts whose rollouts stay healthy (all, with one start)
    for it in range(steps + 1):
        t0 = time.perf_counter()
        (loss, flags), grad = value_and_grad(z)
        bad = _unhealthy(loss, grad, flags, starts)
        if starts > 1:  # a start that fails is frozen; the others go on
            alive &= ~bad
            loss = jnp.where(alive, loss, jnp.inf)
        entry = _entry(it, loss, grad, values_of(z), time.perf_counter() - t0, starts)
        gnorm = entry["grad_norm"]
        history.append(entry)
        if progress:
            shown = " ".join(f"{k}={entry[k]:.5g}" for k in bounds)
            stream = progress if hasattr(progress, "write") else sys.stdout
            alive_note = f" starts={int(alive.sum())}/{starts}" if starts > 1 else ""
            print(
                f"[calibrate] it {it:3d} loss={entry['loss']:.5g} |grad|={gnorm:.3g} {shown}"
                f"{alive_note}",
                file=stream,
                flush=True,
            )
        if np.all(bad if starts == 1 else ~alive):
            error = int(np.bitwise_or.reduce(np.asarray(flags).ravel())) & ~SOFT
            if error:
                raise CalibrationError(
                    f"iteration {it}: the rollout raised error flags {error} "
                    "(capacity overflow or a particle leaving the domain)"
                    + (" in every start" if starts > 1 else "")
                    + ": size the scene's capacities with a forward `simulate` first",
                    history,
                )
            raise CalibrationError(f"iteration {it}: loss or gradient is not finite", history)
        if it == steps:
            break
        if starts > 1:
            keep = jnp.asarray(alive)
            grad = jax.tree_util.tree_map(lambda g, k=keep: jnp.where(k, g, 0.0), grad)
        updates, opt_state = optimizer.update(grad, opt_state, z)
        if starts > 1:
            updates = jax.tree_util.tree_map(lambda u, k=keep: jnp.where(k, u, 0.0), updates)
        z = optax.apply_updates(z, updates)
    best = min(history, key=lambda h: h["loss"])
    final = {k: best[k] for k in bounds}
    result = CalibrationResult(
        set_values(params0, final),
        {k: float(v) for k, v in final.items()},
        history,
        float(final.get("time_offset", 0.0)),
    )
    if out:
        with open(out, "w") as f:
            json.dump(dict(values=result.values, history=history), f, indent=2)
    return result
