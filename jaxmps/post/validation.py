"""Measures that compare a run with references: the dam-break surge front against Martin &
Moyce (1952), and a tank at rest against hydrostatics (and what its pressure noise follows)."""

from __future__ import annotations

import math
from importlib import resources

import jax
import numpy as np

from jaxmps.core import neighbors, operators
from jaxmps.core.config import FLUID, Config


def martin_moyce() -> np.ndarray:
    """Martin & Moyce (1952), a = 2.25 in, n^2 = 2: array (M, 2) of (T, Z), T = t sqrt(2g/a),
    Z = front / a."""
    path = resources.files("jaxmps") / "data" / "martin_moyce_1952_225in.csv"
    return np.loadtxt(str(path), delimiter=",", skiprows=1)


def surge_front(positions: np.ndarray, kinds: np.ndarray, l0: float) -> np.ndarray:
    """Front position per frame: max x over fluid particles plus half a spacing, measured from
    the column's back wall at x = 0 (positions (F, N, 2))."""
    return positions[:, kinds == FLUID, 0].max(axis=1) + 0.5 * l0


def front_error(
    T_sim: np.ndarray, Z_sim: np.ndarray, data: np.ndarray, max_shift: float = 0.3
) -> dict:
    """RMS of Z_sim(T_k - dT) - Z_k over the data points (T_k, Z_k).

    Returns the raw RMS (dT = 0) and the smallest RMS over |dT| <= max_shift (grid of 0.001),
    with that dT; dT > 0 means the experiment lags the simulation. Points whose shifted time
    falls outside the simulated interval are left out (`n_points` says how many were used).
    """

    def rms(shift: float) -> tuple[float, int]:
        t = data[:, 0] - shift
        use = (t >= T_sim[0]) & (t <= T_sim[-1])
        if use.sum() < 3:
            return math.inf, int(use.sum())
        err = np.interp(t[use], T_sim, Z_sim) - data[use, 1]
        return float(np.sqrt(np.mean(err**2))), int(use.sum())

    raw, n_raw = rms(0.0)
    shifts = np.round(np.arange(-max_shift, max_shift + 1e-12, 0.001), 6)
    values = [rms(s)[0] for s in shifts]
    best = int(np.argmin(values))
    return {
        "rms_raw": raw,
        "n_points": n_raw,
        "rms_shifted": float(values[best]),
        "shift": float(shifts[best]),
        "n_points_shifted": rms(float(shifts[best]))[1],
    }


def dam_break_errors(result) -> dict:
    """Front error of a dam-break result against Martin & Moyce (dimensionless by a)."""
    a = result.meta["column_width"]
    g = -float(np.asarray(result.params["gravity"])[1])
    T = np.asarray(result.times) * math.sqrt(2 * g / a)
    Z = surge_front(result.positions, result.kinds, result.config["l0"]) / a
    before_wall = Z < result.meta["tank_width"] / a  # the front stops at the far wall
    last = int(np.argmin(before_wall)) if not before_wall.all() else len(Z)
    last = max(last, 2)
    out = front_error(T[: last + 1], Z[: last + 1], martin_moyce())
    out.update(T=T.tolist(), Z=Z.tolist())
    return out


def _tank(result) -> tuple[float, float, float]:
    """rho, |g| and the water depth h of a tank's result."""
    g = -float(np.asarray(result.params["gravity"])[1])
    return float(result.params["rho"]), g, result.meta["depth"]


def _interior_deviation(result) -> tuple[np.ndarray, np.ndarray]:
    """The interior fluid particles (deeper than 3 l0 below the surface at the first frame) as
    a mask over the fluid, and their (p - rho g (h - y)) / (rho g h) in every frame (F, n)."""
    rho, g, h = _tank(result)
    fluid = result.kinds == FLUID
    y = result.positions[:, fluid, 1]
    interior = y[0] < h - 3 * result.config["l0"]
    ref = rho * g * (h - y)
    return interior, (result.pressures[:, fluid] - ref)[:, interior] / (rho * g * h)


def hydrostatic_errors(result, settle: float = 0.5) -> dict:
    """Tank at rest: compare pressure with p = rho g (h - y), averaged over t >= settle t_end.

    bottom_pressure_error: mean over time and over the lowest fluid row of p, relative to the
        mean of rho g (h - y) there (h = water depth from the scene).
    interior_noise: RMS of (p - rho g (h - y)) / (rho g h) over fluid particles deeper than
        3 l0 below the surface.
    worst_frame_noise: the largest RMS of one frame (every frame after the first counts);
    worst_frame_time: its time; worst_frame_offset: the mean interior deviation of that
        frame / (rho g h) (a whole-field flip shows here, noise averages out);
    noisy_frames: frames whose RMS exceeds 0.1 rho g h.
    max_speed: max |u| over all frames / sqrt(g h); late_max_speed: the same over
        t >= settle t_end; escaped: fluid particles outside the tank.
    """
    rho, g, h = _tank(result)
    l0 = result.config["l0"]
    fluid = result.kinds == FLUID
    t = np.asarray(result.times)
    late = t >= settle * t[-1]
    y = result.positions[:, fluid, 1]
    x = result.positions[:, fluid, 0]
    p = result.pressures[:, fluid]
    ref = rho * g * (h - y)
    bottom = y[0] < l0  # the lowest row: l0/2 above the floor on the lattice, settled or not
    interior, deviation = _interior_deviation(result)
    speed = np.linalg.norm(result.velocities[:, fluid], axis=-1)
    inside = (x > 0) & (x < result.meta["tank_width"]) & (y > 0)
    frame_noise = np.sqrt(np.mean(deviation**2, axis=1))
    worst = 1 + int(np.argmax(frame_noise[1:])) if len(t) > 1 else 0
    return {
        "bottom_pressure_error": float(p[late][:, bottom].mean() / ref[late][:, bottom].mean() - 1),
        "interior_noise": float(
            np.sqrt(np.mean((p - ref)[late][:, interior] ** 2)) / (rho * g * h)
        ),
        "worst_frame_noise": float(frame_noise[worst]),
        "worst_frame_time": float(t[worst]),
        "worst_frame_offset": float(deviation[worst].mean()),
        "noisy_frames": int((frame_noise[1:] > 0.1).sum()),
        "max_speed": float(speed.max() / math.sqrt(g * h)),
        "late_max_speed": float(speed[late].max() / math.sqrt(g * h)),
        "escaped": int((~inside[-1]).sum()),
        "surface_rise": float((y[-1].max() - y[0].max()) / l0),
    }


def number_density_deviation(config: Config, positions: np.ndarray) -> np.ndarray:
    """(n_i - n0) / n0 (frames, n_active) of the fluid and wall particles (the first n_active
    of the scene's order) in each frame of positions (frames, N, d),
    n_i = sum_j w(r_ij) within re_density l0 (operators.number_density) from a neighbour
    search at the frame's positions. A frame whose neighbours overflow the scene's table is
    refused, not cut."""

    @jax.jit
    def one(x):
        table, stats = neighbors.build(config, x)
        return operators.number_density(operators.pairs(config, x, table)), stats.flags

    out = []
    for k, x in enumerate(np.asarray(positions)):
        n, flags = one(x)
        if int(flags):
            raise ValueError(
                f"frame {k}: the neighbour search overflowed (flags {int(flags)}); build the "
                "scene with larger capacities (max_neighbors, row_capacity)"
            )
        out.append(np.asarray(n) / config.n0 - 1.0)
    return np.stack(out)


def density_noise(result, config: Config, settle: float = 0.5, frames: int = 100) -> dict:
    """How much of a tank's interior pressure noise follows the particles' number density.

    Over up to `frames` evenly spaced frames of t >= settle t_end and the interior particles
    of `hydrostatic_errors`, with each frame's mean removed from both: eps = (n - n0)/n0 and
    the deviation (p - rho g (h - y)) / (rho g h). density_rms: the RMS of eps;
    noise_density_corr: their correlation (1: the noise is the density term's answer to the
    lattice's density); noise_per_density: the least-squares slope, in rho g h per unit eps.
    """
    fluid = result.kinds == FLUID
    if not (np.all(fluid[: config.n_fluid]) and fluid.sum() == config.n_fluid):
        raise ValueError("the fluid particles must come first, as the scenes order them")
    t = np.asarray(result.times)
    late = np.flatnonzero(t >= settle * t[-1])
    late = late[np.unique(np.linspace(0, len(late) - 1, min(frames, len(late))).astype(int))]
    interior, deviation = _interior_deviation(result)
    deviation = deviation[late]
    eps = number_density_deviation(config, result.positions[late])[:, : config.n_fluid]
    eps = eps[:, interior]
    deviation = (deviation - deviation.mean(axis=1, keepdims=True)).ravel()
    eps = (eps - eps.mean(axis=1, keepdims=True)).ravel()
    return {
        "density_rms": float(np.sqrt(np.mean(eps**2))),
        "noise_density_corr": float(np.corrcoef(deviation, eps)[0, 1]),
        "noise_per_density": float(np.dot(deviation, eps) / np.dot(eps, eps)),
    }


def fluid_energy(result) -> np.ndarray:
    """Kinetic + potential energy per unit depth of the fluid per frame, E = sum_i m (|u_i|^2 / 2
    + g y_i) with m = rho l0^2 [J/m]; for a closed tank at rest or sloshing freely it must not
    grow (viscosity and the pressure solve only dissipate)."""
    fluid = result.kinds == FLUID
    rho = float(np.asarray(result.params["rho"]))
    g = -float(np.asarray(result.params["gravity"])[1])
    m = rho * result.config["l0"] ** 2
    u2 = (result.velocities[:, fluid] ** 2).sum(-1)
    return m * (0.5 * u2 + g * result.positions[:, fluid, 1]).sum(-1)
