"""Twin experiments: recover known parameters from a synthetic pressure history.

    python -m experiments.validation.twin [--case sway shifting] [--iterations 40]

sway: tank 0.4 x 0.2 m (l0 = 0.02 m, sun preset) swayed by Sway(A = 0.02 m = 0.05 L,
omega = 6 rad/s) for 0.4 s (280 steps); the 'measurement' is the pressure at both walls
(y = 0.05 m, gauge radius 3 l0) from the true motion. Fit A and omega from A0 = 0.012 m
(-40 %) and omega0 = 7.8 rad/s (+30 %).
shifting: dam break (a = 0.146 m, l0 = a/10, sun) for 0.2 s (230 steps), pressure at the foot
of both walls (y = 0.03 m, radius 0.045 m), true shifting coefficient C = 0.01; fit C from
C0 = 0.015 (+50 %).
Record and run are compared after the same 0.05 s moving average (calibrate(smooth=...)).
Why short windows, large gauges and the average: the particle pressure carries a noise of a
few % of rho g h whose fine structure two runs lose in common after a few hundred steps (it
decorrelates from round-off, and the exact gradient grows by orders of magnitude:
experiments/validation/gradient_length.py); a small forcing or an unfiltered record makes the loss a
rough function of the parameters.
Each case runs without noise and with Gaussian noise of 5 % of the record's standard
deviation added (seed 0). Adam on the bounded (sigmoid) reparametrisation with a learning
rate halving every 10 iterations; the result is the iterate of lowest loss. Reports the
relative error of each fitted parameter, the final loss and the time per iteration. Writes
experiments/validation/results/twin.{md,csv} and twin_<case>.png (loss and parameter histories).
"""

from __future__ import annotations

import argparse
import os
import time

import matplotlib
import numpy as np
import optax

import jaxmps
from experiments import REFERENCE_METHOD
from experiments.validation import RESULTS, write_table
from jaxmps import scenes
from jaxmps.app.calibrate import moving_average
from jaxmps.core.motion import Sway
from jaxmps.core.probes import PressureProbe
from jaxmps.core.state import as_motion_arrays

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def sway_case():
    probes = [
        PressureProbe("p_left", 0.0, 0.05, radius=0.06),
        PressureProbe("p_right", 0.4, 0.05, radius=0.06),
    ]
    scene = scenes.sloshing(
        length=0.4,
        depth=0.2,
        l0=0.02,
        motion=Sway(0.02, 6.0),
        probes=probes,
        method=REFERENCE_METHOD,
    )
    truth = {"motion.amplitude": 0.02, "motion.omega": 6.0}
    start = scene.params.replace(motion=as_motion_arrays(Sway(0.012, 7.8), "float64"))
    bounds = {"motion.amplitude": (0.002, 0.06), "motion.omega": (3.0, 10.0)}
    return scene, 0.4, truth, start, bounds, {"motion.amplitude": 0.012, "motion.omega": 7.8}


def shifting_case():
    a = 0.146
    probes = [
        PressureProbe("p_left", 0.0, 0.03, radius=0.045),
        PressureProbe("p_right", 4 * a, 0.03, radius=0.045),
    ]
    scene = scenes.dam_break(l0=a / 10, probes=probes, method=REFERENCE_METHOD)
    truth = {"shift_coefficient": 0.01}
    start = scene.params.replace(shift_coefficient=np.asarray(0.015))
    bounds = {"shift_coefficient": (0.001, 0.05)}
    return scene, 0.2, truth, start, bounds, {"shift_coefficient": 0.015}


CASES = {"sway": sway_case, "shifting": shifting_case}
SMOOTH = 0.05  # s: the moving average applied to the record and, in the loss, to the run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--case", nargs="+", default=list(CASES))
    ap.add_argument("--iterations", type=int, default=40)
    args = ap.parse_args()
    rows = []
    for name in args.case:
        scene, t_end, truth, start, bounds, start_values = CASES[name]()
        n_steps = int(round(t_end / float(scene.params.dt)))
        scene = jaxmps.fit_capacities(scene, n_steps, params=start)
        scene = jaxmps.fit_capacities(scene, n_steps)
        _, diag = jaxmps.rollout(scene, n_steps)
        t = np.asarray(diag.time)
        width = round(SMOOTH / float(scene.params.dt))
        clean = {
            p.name: np.asarray(moving_average(diag.probes[:, k], width))
            for k, p in enumerate(scene.config.probes)
        }
        rng = np.random.default_rng(0)
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
        for noise in (0.0, 0.05):
            target = {
                k: (t, v + noise * np.std(v) * rng.standard_normal(len(v)))
                for k, v in clean.items()
            }
            schedule = optax.exponential_decay(0.2, 10, 0.5)
            t0 = time.perf_counter()
            fit = jaxmps.calibrate(
                scene,
                target,
                bounds,
                params0=start,
                n_steps=n_steps,
                steps=args.iterations,
                optimizer=optax.adam(schedule),
                smooth=width * float(scene.params.dt),
                progress=True,
                out=os.path.join(RESULTS, f"twin_{name}_noise{noise:g}.json"),
            )
            seconds = time.perf_counter() - t0
            row = dict(case=name, noise=noise, particles=scene.config.n_total, steps=n_steps)
            for k, v in truth.items():
                row[f"{k} true"] = v
                row[f"{k} start"] = start_values[k]
                row[f"{k} fitted"] = fit.values[k]
                row[f"{k} rel_err"] = abs(fit.values[k] - v) / abs(v)
            best = min(fit.history, key=lambda h: h["loss"])
            row.update(
                loss_start=fit.history[0]["loss"],
                loss_best=best["loss"],
                best_iteration=best["iteration"],
                s_per_iteration=seconds / len(fit.history),
            )
            rows.append(row)
            print(row, flush=True)
            it = [h["iteration"] for h in fit.history]
            axes[0].semilogy(it, [h["loss"] for h in fit.history], label=f"noise {noise:g}")
            for k, v in truth.items():
                axes[1].plot(it, [h[k] / v for h in fit.history], label=f"{k}, noise {noise:g}")
        axes[0].set(xlabel="iteration", ylabel="loss")
        axes[1].axhline(1.0, color="k", lw=0.5)
        axes[1].set(xlabel="iteration", ylabel="fitted / true")
        for ax in axes:
            ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(os.path.join(RESULTS, f"twin_{name}.png"), dpi=120)
    write_table("twin", rows)


if __name__ == "__main__":
    main()
