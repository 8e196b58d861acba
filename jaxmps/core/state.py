"""State and parameter pytrees.

`State` is what the step transforms; `Params` holds the numbers one may differentiate or change
without recompiling. Both are dataclasses registered with `jax.tree_util`, so they pass through
`jit`, `scan`, `grad` and `vmap` as ordinary pytrees.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np


def _register(cls):
    fields = [f.name for f in dataclasses.fields(cls)]
    jax.tree_util.register_dataclass(cls, data_fields=fields, meta_fields=[])
    return cls


@_register
@dataclass
class State:
    """Particle state at time t (fluid, then wall, then dummy rows).

    position (N, 2) [m], velocity (N, 2) [m/s], pressure (N,) [Pa] (zero for dummy particles),
    time () [s], step () int.
    """

    position: jnp.ndarray
    velocity: jnp.ndarray
    pressure: jnp.ndarray
    time: jnp.ndarray
    step: jnp.ndarray

    def replace(self, **changes) -> State:
        return dataclasses.replace(self, **changes)


@_register
@dataclass
class Params:
    """Differentiable parameters of a run.

    dt: time step [s]; dt_ref: the time scale of the mixed source's density term [s] (the
    scene's Courant step, see pressure.mixed_source); gravity (2,) [m/s^2]; rho: density
    [kg/m^3]; nu: kinematic viscosity [m^2/s]; gamma: relaxation of the number-density PPE
    source (1 in Koshizuka & Oka 1996, 0.2 in the textbook sample code); shift_coefficient:
    C of the particle shifting (shifting.py; used only when Config.shifting is on); motion:
    the tank motion (`jaxmps.core.motion`, a pytree of differentiable numbers) or None for a
    fixed tank; av_alpha: alpha of the artificial viscosity (Config.artificial_viscosity;
    None when not given, read as 0).
    """

    dt: jnp.ndarray
    dt_ref: jnp.ndarray
    gravity: jnp.ndarray
    rho: jnp.ndarray
    nu: jnp.ndarray
    gamma: jnp.ndarray
    shift_coefficient: jnp.ndarray
    motion: object = None
    av_alpha: object = None

    def replace(self, **changes) -> Params:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "av_alpha" and v is None:
                continue
            if f.name == "motion":
                out[f.name] = (
                    None
                    if v is None
                    else {
                        "type": type(v).__name__,
                        **{
                            g.name: np.asarray(getattr(v, g.name)).tolist()
                            for g in dataclasses.fields(v)
                        },
                    }
                )
            else:
                out[f.name] = np.asarray(v).tolist()
        return out


def get_path(params, path: str):
    """The leaf of `params` at a dotted path ("gamma", "motion.omega"); AttributeError if
    there is none."""
    obj = params
    for part in path.split("."):
        obj = getattr(obj, part)
    return obj


def with_path(params, path: str, value):
    """`params` with the leaf at the dotted `path` replaced by `value`."""
    head, _, rest = path.partition(".")
    child = getattr(params, head)
    new = value if not rest else with_path(child, rest, value)
    return dataclasses.replace(params, **{head: new})


def check_physical(values: dict) -> None:
    """Refuse physically meaningless parameters before anything is built: rho > 0,
    nu >= 0, gamma >= 0, shift_coefficient >= 0, dt and dt_ref > 0, all finite, and a finite
    gravity vector of two components. Raises ValueError naming every bad value."""
    problems = []
    rules = {
        "rho": (lambda v: v > 0, "> 0 [kg/m^3]"),
        "nu": (lambda v: v >= 0, ">= 0 [m^2/s]"),
        "gamma": (lambda v: v >= 0, ">= 0"),
        "shift_coefficient": (lambda v: v >= 0, ">= 0"),
        "av_alpha": (lambda v: v >= 0, ">= 0"),
        "dt": (lambda v: v > 0, "> 0 [s]"),
        "dt_ref": (lambda v: v > 0, "> 0 [s]"),
    }
    for name, (ok, rule) in rules.items():
        if name not in values or values[name] is None:
            continue
        try:
            if isinstance(values[name], (str, bytes, bool, np.bool_)):
                raise TypeError
            v = float(values[name])
        except (TypeError, ValueError):
            problems.append(f"{name} must be a number {rule}, got {values[name]!r}")
            continue
        if not (np.isfinite(v) and ok(v)):
            problems.append(f"{name} must be finite and {rule}, got {values[name]!r}")
    if values.get("gravity") is not None:
        g = np.asarray(values["gravity"], dtype=float)
        if g.shape != (2,) or not np.all(np.isfinite(g)):
            problems.append(
                f"gravity must be two finite components [m/s^2], got {values['gravity']!r}"
            )
    if problems:
        raise ValueError("invalid parameters: " + "; ".join(problems))


def make_params(
    dt: float,
    *,
    gravity: tuple[float, float] = (0.0, -9.81),
    rho: float = 1000.0,
    nu: float = 1.0e-6,
    gamma: float = 0.2,
    shift_coefficient: float = 0.0,
    motion=None,
    av_alpha: float | None = None,
    dt_ref: float | None = None,
    dtype: str = "float64",
) -> Params:
    """Params with every leaf an array of `dtype` (checked by `check_physical`)."""
    check_physical(
        dict(
            dt=dt,
            dt_ref=dt_ref,
            gravity=gravity,
            rho=rho,
            nu=nu,
            gamma=gamma,
            shift_coefficient=shift_coefficient,
            av_alpha=av_alpha,
        )
    )
    as_array = lambda v: jnp.asarray(v, dtype=dtype)  # noqa: E731
    return Params(
        dt=as_array(dt),
        dt_ref=as_array(dt if dt_ref is None else dt_ref),
        gravity=as_array(gravity),
        rho=as_array(rho),
        nu=as_array(nu),
        gamma=as_array(gamma),
        shift_coefficient=as_array(shift_coefficient),
        motion=None if motion is None else as_motion_arrays(motion, dtype),
        av_alpha=None if av_alpha is None else as_array(av_alpha),
    )


def as_motion_arrays(motion, dtype: str):
    """The motion with every numeric leaf an array of `dtype`."""
    return jax.tree_util.tree_map(lambda v: jnp.asarray(np.asarray(v), dtype=dtype), motion)
