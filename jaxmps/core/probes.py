"""Pressure and water-level gauges, evaluated inside the rollout after every step.

Probes are static (frozen dataclasses in Config.probes): a scene without probes compiles no
probe work. Positions are in the tank frame (fixed to the tank).

PressureProbe(name, x, y, radius): kernel-weighted mean of the fluid pressure near the point,
    p_g = sum_j W_j p_j / sum_j W_j,  W_j = (1 - |r_j - r_g|^2 / R^2)^2 for |r_j - r_g| < R,
    over fluid particles. A gauge that sees no fluid particle within R is dry: it reads 0
    (atmospheric gauge pressure), never an arbitrary number. Default R = 2 l0; a gauge on a
    wall sees the fluid on its side only, as a transducer does.
LevelProbe(name, x, width): water depth at x as the fluid volume per unit length in a tent
    window T(s) = max(0, 1 - |s - x|/b) of half-width b (default 2 l0),
    h = sum_j T(x_j) l0^2 / (l0 sum_c T(x_c)),
    with x_c the lattice columns inside the tank (so a gauge next to a wall, whose window is
    cut by the wall, still reads the depth of a flat surface exactly),
    which is smooth in the particle positions (differentiable) and does not jump with single
    splashing particles the way a "highest particle" rule does.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from jaxmps.core import neighbors
from jaxmps.core.config import Config


@dataclass(frozen=True)
class PressureProbe:
    name: str
    x: float
    y: float
    radius: float | None = None  # m; None: 2 l0


@dataclass(frozen=True)
class LevelProbe:
    name: str
    x: float
    width: float | None = None  # half-width b of the tent window, m; None: 2 l0
    norm: float | None = None  # l0 sum_c T(x_c), set by `resolve`


_RESERVED = "/$\\"  # characters a probe name cannot carry into the result file and the plots


def resolve(probes, l0: float, box: tuple[float, float, float, float]) -> tuple:
    """Fill default radii/widths and refuse probes outside the tank box (x0, x1, y0, y1)."""
    x0, x1, y0, y1 = box
    out = []
    names = set()
    for p in probes:
        if not isinstance(p.name, str) or not p.name.strip():
            raise ValueError(f"a probe needs a name (a non-empty string), got {p.name!r}")
        bad = sorted(set(p.name) & set(_RESERVED))
        if bad:
            raise ValueError(
                f"probe name {p.name!r} contains {' '.join(bad)}: '/' separates HDF5 groups "
                "and '$' starts matplotlib mathtext; use letters, digits, '_', '-' or '.'"
            )
        if p.name in names:
            raise ValueError(f"two probes are named {p.name!r}")
        names.add(p.name)
        tol = 1e-9 * max(abs(x1), 1.0)
        if not (x0 - tol <= p.x <= x1 + tol):
            raise ValueError(
                f"probe {p.name!r} at x = {p.x} m lies outside the tank ({x0} .. {x1} m)"
            )
        if isinstance(p, PressureProbe):
            if not (y0 - tol <= p.y <= y1 + tol):
                raise ValueError(
                    f"probe {p.name!r} at y = {p.y} m lies outside the tank ({y0} .. {y1} m)"
                )
            radius = 2 * l0 if p.radius is None else p.radius
            if radius <= 0:
                raise ValueError(f"probe {p.name!r}: radius must be > 0")
            out.append(PressureProbe(p.name, float(p.x), float(p.y), float(radius)))
        elif isinstance(p, LevelProbe):
            width = 2 * l0 if p.width is None else p.width
            if width <= 0:
                raise ValueError(f"probe {p.name!r}: width must be > 0")
            columns = x0 + (np.arange(round((x1 - x0) / l0)) + 0.5) * l0
            norm = l0 * float(np.maximum(0.0, 1.0 - np.abs(columns - p.x) / width).sum())
            out.append(LevelProbe(p.name, float(p.x), float(width), norm))
        else:
            raise TypeError(f"not a probe: {p!r}")
    return tuple(out)


def measure(config: Config, position: jnp.ndarray, pressure: jnp.ndarray) -> jnp.ndarray:
    """Values of config.probes (P,) for the fluid particles of a state."""
    nf = config.n_fluid
    x = position[:nf]
    p = pressure[:nf]
    parked = neighbors.parked(config, position)
    values = []
    for probe in config.probes:
        if isinstance(probe, PressureProbe):
            d2 = (x[:, 0] - probe.x) ** 2 + (x[:, 1] - probe.y) ** 2
            w = jnp.where(d2 < probe.radius**2, (1.0 - d2 / probe.radius**2) ** 2, 0.0)
            total = jnp.sum(w)
            safe = jnp.where(total > 0, total, 1.0)
            values.append(jnp.where(total > 0, jnp.sum(w * p) / safe, 0.0))
        else:
            tent = jnp.maximum(0.0, 1.0 - jnp.abs(x[:, 0] - probe.x) / probe.width)
            tent = jnp.where(parked, 0.0, tent)  # a parked splash is no longer water here
            values.append(jnp.sum(tent) * config.l0**2 / probe.norm)
    if not values:
        return jnp.zeros((0,), position.dtype)
    return jnp.stack(values)
