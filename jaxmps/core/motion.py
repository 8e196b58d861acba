"""Tank motions and the fictitious forces they imply, for simulation in the tank-fixed frame.

Walls and the domain stay fixed; the fluid feels the body force f(x, u, t) per unit mass:

- translation X(t) (Sway: horizontal, Heave: vertical):      f = g - X''(t)
- rotation theta(t) about a pivot (Pitch), r = x - pivot, Omega = theta' e_z:
      f = R(-theta) g - theta'' e_z x r - 2 theta' e_z x u + theta'^2 r
  (rotated gravity, Euler, Coriolis and centrifugal terms; e_z x (a, b) = (-b, a)).

Each motion is a pytree whose numbers (amplitude, omega, phase, ramp, ...) are differentiable
parameters; its class decides what is compiled (a scene without motion compiles none of
this). Derivatives of the prescribed motion come from autodiff of the displacement, so the
fictitious force is exactly minus the second derivative of the motion itself. `ramp` > 0
multiplies the motion by a smooth start s(t) = (1 - cos(pi t / ramp)) / 2 for t < ramp.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import jax
import jax.numpy as jnp


def _register(cls):
    fields = dataclasses.fields(cls)
    meta = [f.name for f in fields if f.metadata.get("static")]
    data = [f.name for f in fields if not f.metadata.get("static")]
    jax.tree_util.register_dataclass(cls, data_fields=data, meta_fields=meta)
    return cls


def smooth_start(t, ramp):
    """s(t) = (1 - cos(pi t/ramp))/2 for 0 <= t < ramp, 1 after (and 1 when ramp <= 0)."""
    ramp_safe = jnp.where(ramp > 0, ramp, 1.0)
    inside = (ramp > 0) & (t < ramp)
    return jnp.where(inside, 0.5 * (1.0 - jnp.cos(jnp.pi * jnp.clip(t, 0.0) / ramp_safe)), 1.0)


def _harmonic(amplitude, omega, phase, ramp, t):
    return amplitude * jnp.sin(omega * t + phase) * smooth_start(t, ramp)


def _derivatives(f, t):
    """(f(t), f'(t), f''(t)) by forward-mode autodiff."""
    d1 = jax.grad(f)
    return f(t), d1(t), jax.grad(d1)(t)


class Translation:
    """Mixin: body force g - X''(t) with X along `axis`."""

    axis = (1.0, 0.0)

    def displacement(self, t):  # pragma: no cover - each subclass defines it
        raise NotImplementedError

    def acceleration(self, t) -> jnp.ndarray:
        a = jax.grad(jax.grad(self.displacement))(jnp.asarray(t, dtype=float))
        return a * jnp.asarray(self.axis)

    def body_force(self, gravity, t, x, u):
        return gravity - self.acceleration(t)

    def wall_body_force(self, gravity, t, x):
        """f at wall positions x (zero velocity): g - X''."""
        return jnp.broadcast_to(gravity - self.acceleration(t), x.shape)


@_register
@dataclass
class Sway(Translation):
    """Horizontal motion X(t) = A sin(omega t + phase) s(t) [m]."""

    amplitude: jnp.ndarray
    omega: jnp.ndarray
    phase: jnp.ndarray = 0.0
    ramp: jnp.ndarray = 0.0
    axis = (1.0, 0.0)

    def displacement(self, t):
        return _harmonic(self.amplitude, self.omega, self.phase, self.ramp, t)


@_register
@dataclass
class Heave(Sway):
    """Vertical motion Y(t) = A sin(omega t + phase) s(t) [m] (the fields of Sway)."""

    axis = (0.0, 1.0)


@_register
@dataclass
class Pitch:
    """Rotation theta(t) = A sin(omega t + phase) s(t) [rad] about `pivot` (tank frame, m)."""

    amplitude: jnp.ndarray
    omega: jnp.ndarray
    phase: jnp.ndarray = 0.0
    pivot: jnp.ndarray = (0.0, 0.0)
    ramp: jnp.ndarray = 0.0

    def angle(self, t):
        return _harmonic(self.amplitude, self.omega, self.phase, self.ramp, t)

    def body_force(self, gravity, t, x, u):
        th, w, dw = _derivatives(self.angle, jnp.asarray(t, dtype=float))
        c, s = jnp.cos(th), jnp.sin(th)
        g = jnp.stack([c * gravity[0] + s * gravity[1], -s * gravity[0] + c * gravity[1]])
        r = x - jnp.asarray(self.pivot)
        cross = lambda v: jnp.stack([-v[..., 1], v[..., 0]], axis=-1)  # noqa: E731  e_z x v
        return g - dw * cross(r) - 2.0 * w * cross(u) + w**2 * r

    def wall_body_force(self, gravity, t, x):
        return self.body_force(gravity, t, x, jnp.zeros_like(x))


@_register
@dataclass
class Sampled:
    """A measured motion: samples (times, values) of a displacement [m] (`kind` "sway" or
    "heave") or an angle [rad] ("pitch", about `pivot`), interpolated by a Catmull-Rom cubic
    (C1: positions and velocities continuous, accelerations piecewise linear). The values are
    differentiable; the sample times are fixed."""

    times: jnp.ndarray
    values: jnp.ndarray
    pivot: jnp.ndarray = (0.0, 0.0)
    kind: str = dataclasses.field(default="sway", metadata=dict(static=True))

    def __post_init__(self):
        if self.kind not in ("sway", "heave", "pitch"):
            raise ValueError(f"Sampled.kind must be 'sway', 'heave' or 'pitch', got {self.kind!r}")

    def value(self, t):
        ts = jnp.asarray(self.times)
        v = jnp.asarray(self.values)
        k = jnp.clip(jnp.searchsorted(ts, t, side="right") - 1, 0, ts.shape[0] - 2)
        t0, t1 = ts[k], ts[k + 1]
        h = t1 - t0
        s = jnp.clip((t - t0) / h, 0.0, 1.0)
        vm = v[jnp.maximum(k - 1, 0)]
        v0, v1 = v[k], v[k + 1]
        vp = v[jnp.minimum(k + 2, v.shape[0] - 1)]
        m0 = 0.5 * (v1 - vm)
        m1 = 0.5 * (vp - v0)
        h00 = 2 * s**3 - 3 * s**2 + 1
        h10 = s**3 - 2 * s**2 + s
        h01 = -2 * s**3 + 3 * s**2
        h11 = s**3 - s**2
        return h00 * v0 + h10 * m0 + h01 * v1 + h11 * m1

    def _as_motion(self):
        if self.kind == "pitch":
            return _SampledPitch(self)
        return _SampledTranslation(self)

    def body_force(self, gravity, t, x, u):
        return self._as_motion().body_force(gravity, t, x, u)

    def wall_body_force(self, gravity, t, x):
        return self._as_motion().wall_body_force(gravity, t, x)


class _SampledTranslation(Translation):
    def __init__(self, sampled: Sampled):
        self.sampled = sampled
        self.axis = (1.0, 0.0) if sampled.kind == "sway" else (0.0, 1.0)

    def displacement(self, t):
        return self.sampled.value(t)


class _SampledPitch(Pitch):
    def __init__(self, sampled: Sampled):
        self.sampled = sampled
        self.pivot = sampled.pivot

    def angle(self, t):
        return self.sampled.value(t)
