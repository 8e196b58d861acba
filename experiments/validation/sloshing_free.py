"""Free sloshing at small amplitude: the first-mode period against linear theory.

    python -m experiments.validation.sloshing_free [--depths 0.2 0.3 0.5] [--resolutions 50]
        [--periods 3]

Tank L = 1 m, first mode started with amplitude A = 0.005 L (scenes.sloshing(initial_wave=A)).
The period and damping come from a least-squares fit of a damped sinusoid
c + a exp(-zeta w t) sin(w t + phi) to the horizontal centre of mass of the water (a global
measure, insensitive to the particle noise at the surface; a negative damping ratio means the
amplitude grows), and independently from the mean spacing of its zero crossings; theory:
w1^2 = (pi g / L) tanh(pi h / L). Writes experiments/validation/results/sloshing_free.{md,csv}.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

import jaxmps
from experiments.validation import write_table
from jaxmps import scenes


def fit_damped_sine(t: np.ndarray, y: np.ndarray, omega_guess: float) -> tuple[float, float]:
    """(omega, zeta) of the best fit c + exp(-zeta w t)(a sin w t + b cos w t)."""
    best = (math.inf, omega_guess, 0.0)
    for zeta in np.linspace(-0.1, 0.1, 81):
        for omega in omega_guess * np.linspace(0.85, 1.15, 601):
            e = np.exp(-zeta * omega * t)
            basis = np.stack([np.ones_like(t), e * np.sin(omega * t), e * np.cos(omega * t)], 1)
            coef, *_ = np.linalg.lstsq(basis, y, rcond=None)
            err = float(np.sum((basis @ coef - y) ** 2))
            if err < best[0]:
                best = (err, float(omega), float(zeta))
    return best[1], best[2]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--depths", type=float, nargs="+", default=[0.2, 0.3, 0.5])
    ap.add_argument("--resolutions", type=int, nargs="+", default=[50], help="L / l0")
    ap.add_argument("--periods", type=float, default=3.0)
    ap.add_argument("--method", default="sun")
    args = ap.parse_args()
    length, rows = 1.0, []
    for n in args.resolutions:
        for depth in args.depths:
            s = scenes.sloshing(
                length=length,
                depth=depth,
                l0=length / n,
                initial_wave=0.005 * length,
                method=args.method,
            )
            w1 = s.meta["omega1"]
            t_end = args.periods * 2 * math.pi / w1
            r = jaxmps.simulate(s, t_end, progress=False, save_every=4)
            fluid = r.kinds == jaxmps.FLUID
            x_cm = r.positions[:, fluid, 0].mean(axis=1)
            omega, zeta = fit_damped_sine(r.times, x_cm, w1)
            y = x_cm - x_cm.mean()
            cross = r.times[1:][np.diff(np.sign(y)) != 0]
            T_cross = 2 * float(np.mean(np.diff(cross))) if len(cross) > 2 else math.nan
            rows.append(
                dict(
                    h_over_L=depth / length,
                    l0=f"L/{n}",
                    fluid=s.config.n_fluid,
                    T_theory_s=2 * math.pi / w1,
                    T_sim_s=2 * math.pi / omega,
                    T_zero_crossings_s=T_cross,
                    period_error=w1 / omega - 1,
                    damping_ratio=zeta,
                    steps=r.summary["steps"],
                    run_s=r.summary["run_time_s"],
                    ms_per_step=1e3 * r.summary["time_per_step_s"],
                )
            )
            print(rows[-1], flush=True)
    tag = "" if args.resolutions == [50] else "_L" + "_".join(map(str, args.resolutions))
    write_table(f"sloshing_free_{args.method}{tag}", rows)


if __name__ == "__main__":
    main()
