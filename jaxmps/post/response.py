"""Response curves of an ensemble: per-member probe statistics, linear sloshing theory of a
swayed tank, and the plot of each probe against the varied parameter.

Linear theory (potential flow, tank x in [0, L], depth h, sway X(t) along x, in the tank
frame): the elevation is a sum over the antisymmetric modes n = 1, 3, 5, ... with
k_n = n pi / L and omega_n^2 = g k_n tanh(k_n h),

    eta(x, t) = sum_n c_n cos(k_n x) q_n(t),   q_n'' + omega_n^2 q_n = -(omega_n^2 / g) X''(t),
    c_n = -4 / (L k_n^2) (the modal weights of the horizontal field x - L/2),

from rest (q_n = q_n' = 0). With X = A sin(omega t) and no ramp the steady part at the wall x = 0
is eta = (X''(t) / g) sum_n (4 / (L k_n^2)) omega_n^2 / (omega_n^2 - omega^2), whose
omega -> 0 limit is the quasi-static tilt (X''/g)(L/2): the water piles against the wall the
tank accelerates away from (Faltinsen & Timokha 2009, "Sloshing", ch. 5). The modal
equations are integrated here (classical RK4, 200 steps per forcing period) for the motion
the simulation used, ramp included, so the transient free oscillations that a record of
finite length contains are in the theory too. Near omega_1 the undamped theory grows
without bound within the record; compare away from resonance.
"""

from __future__ import annotations

import math

import numpy as np


def probe_statistics(times: np.ndarray, values: np.ndarray, t_from: float = 0.0) -> dict:
    """Per member (rows of values (M, S)): the peak of the value, its RMS change from the
    first value, and its largest change from the first value (the amplitude of an
    elevation or of a dynamic pressure), over t >= t_from; NaN samples (a failed member's)
    are left out."""
    keep = times >= t_from
    change = values - values[:, :1]
    with np.errstate(all="ignore"):
        return dict(
            peak=np.nanmax(np.where(keep, values, np.nan), axis=1),
            rms=np.sqrt(np.nanmean(np.where(keep, change**2, np.nan), axis=1)),
            amplitude=np.nanmax(np.where(keep, np.abs(change), np.nan), axis=1),
        )


def sway_elevation(
    x: float,
    times: np.ndarray,
    displacement,
    length: float,
    depth: float,
    g: float = 9.81,
    modes: int = 15,
    steps_per_period: int = 200,
    period: float | None = None,
) -> np.ndarray:
    """Linear-theory elevation eta(x, t) [m] at the times asked (see the module docstring) for
    a sway displacement X(t) [m] (a callable of an array of times, e.g. Sway.displacement
    vectorised), `modes` antisymmetric modes; the step is period / steps_per_period (period:
    the forcing's, default the first mode's)."""
    omega1 = math.sqrt(g * math.pi / length * math.tanh(math.pi * depth / length))
    h = (period or 2 * math.pi / omega1) / steps_per_period
    n_steps = max(1, math.ceil(times.max() / h))
    t = np.linspace(0.0, n_steps * h, n_steps + 1)
    accel = _second_derivative(displacement, t, h)
    eta = np.zeros_like(t)
    for n in range(1, 2 * modes, 2):
        k = n * math.pi / length
        w2 = g * k * math.tanh(k * depth)
        q = _modal(w2, -w2 / g * accel, h)
        eta += -4.0 / (length * k**2) * math.cos(k * x) * q
    return np.interp(times, t, eta)


def _second_derivative(f, t: np.ndarray, h: float) -> np.ndarray:
    """X''(t) by the central difference of step h/4 (X is smooth: a sine times a ramp)."""
    d = h / 4
    return (np.asarray(f(t + d)) - 2 * np.asarray(f(t)) + np.asarray(f(t - d))) / d**2


def _modal(w2: float, force: np.ndarray, h: float) -> np.ndarray:
    """q'' + w2 q = force(t) from rest, RK4 on the grid of step h (force at the grid points,
    midpoints by linear interpolation)."""
    q, v = 0.0, 0.0
    out = np.empty_like(force)
    out[0] = 0.0
    for i in range(len(force) - 1):
        f0, f1 = force[i], force[i + 1]
        fm = 0.5 * (f0 + f1)
        k1q, k1v = v, f0 - w2 * q
        k2q, k2v = v + 0.5 * h * k1v, fm - w2 * (q + 0.5 * h * k1q)
        k3q, k3v = v + 0.5 * h * k2v, fm - w2 * (q + 0.5 * h * k2q)
        k4q, k4v = v + h * k3v, f1 - w2 * (q + h * k3q)
        q += h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
        v += h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        out[i + 1] = q
    return out


def natural_periods(length: float, depth: float, modes: int = 3, g: float = 9.81) -> list[float]:
    """T_n = 2 pi / omega_n of the first `modes` sloshing modes [s]."""
    out = []
    for n in range(1, modes + 1):
        k = n * math.pi / length
        out.append(2 * math.pi / math.sqrt(g * k * math.tanh(k * depth)))
    return out


def response_plot(
    varied: dict,
    stats: dict,
    path: str,
    *,
    periods: list[float] | None = None,
    theory: dict | None = None,
    status: list | None = None,
) -> str:
    """One panel per probe: its amplitude against the first varied parameter (one line per
    value of a second one), failed members marked x at the axis; `periods`: natural periods
    drawn as vertical lines when the varied parameter is a period (motion.period) or
    frequencies 2 pi / T_n when it is motion.omega; theory: {probe: (M,) linear-theory
    amplitudes} drawn dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = list(varied)
    x = np.asarray(varied[keys[0]], dtype=float)
    groups = np.asarray(varied[keys[1]]) if len(keys) > 1 else np.zeros(len(x))
    ok = np.array([s == "complete" for s in status]) if status else np.ones(len(x), bool)
    fig, axes = plt.subplots(len(stats), 1, figsize=(6.5, 2.6 * len(stats)), squeeze=False)
    for ax, (name, s) in zip(axes[:, 0], stats.items(), strict=True):
        for g in np.unique(groups):
            sel = groups == g
            label = f"{keys[1]} = {g:g}" if len(keys) > 1 else "jaxmps"
            ax.plot(x[sel & ok], s["amplitude"][sel & ok], "o-", ms=3, label=label)
        if np.any(~ok):
            ax.plot(x[~ok], np.zeros(np.sum(~ok)), "rx", label="failed")
        if theory and name in theory:
            ax.plot(x, theory[name], "k--", lw=1, label="linear theory")
        for n, T in enumerate(periods or [], start=1):
            at = {"motion.period": T, "motion.omega": 2 * math.pi / T}.get(keys[0])
            if at is not None and x.min() <= at <= x.max():
                ax.axvline(at, color="0.6", lw=0.8, ls=":")
                ax.text(at, ax.get_ylim()[1], f" mode {n}", color="0.4", fontsize=7, va="top")
        ax.set_ylabel(f"{name}: max |change|")
        ax.legend(fontsize=7)
    axes[-1, 0].set_xlabel(keys[0])
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
