"""Gradients of rollouts against central finite differences, and the cost of checkpointing.

    python -m experiments.validation.gradient_check [--scene sloshing|dam-break] [--steps 200]
                                         [--method sun] [--cg-tol 1e-12]

sloshing: tank 0.4 x 0.2 m (l0 = 0.02 m) swayed by Sway(A = 0.01 m, omega = 6 rad/s, phase
0.3), loss = mean over steps of (p_wall - 2000 Pa)^2 / 1e6 from a pressure probe on the left
wall; parameters: sway amplitude, omega, phase, gamma, shifting coefficient C.
dam-break: Martin & Moyce column (a = 0.146 m, l0 = a/10), loss = mean over steps of
(p_foot / rho g 2a)^2 from a probe at the foot of the left wall; parameters: gamma, C, nu,
g (the magnitude of gravity).

jax.grad against central differences (f(v + h) - f(v - h)) / 2h with h = 1e-4 ... 1e-7 times
the value, float64, CG tolerance --cg-tol (tight, so solver noise does not swamp small h).
The loss is only piecewise smooth: a particle crossing the free-surface threshold
n* < beta n0 switches its PPE row, which jax.grad (correctly) treats as constant, so a finite
difference whose +h and -h runs differ in that set measures a jump, not the derivative. The
column `surface_switches` counts the steps at which the two runs have a different number of
surface particles (0 = the difference quotient stays on one smooth piece). Then the number of
CG iterations of the forward solves and of the adjoint solves in the backward pass (counted
with a debug callback in this script only), and the value+grad time of the plain and the
checkpointed rollout (chunk = sqrt(steps)) as a ratio to the forward run.
Writes experiments/validation/results/gradient_check_<scene>_<method>.{md,csv} and
gradient_cost_<scene>_<method>.{md,csv}.
"""

from __future__ import annotations

import argparse
import math
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxmps
from experiments.validation import write_table
from jaxmps import scenes
from jaxmps.core import pressure
from jaxmps.core.motion import Sway
from jaxmps.core.probes import PressureProbe

STEPS_H = (1e-4, 1e-5, 1e-6, 1e-7)


def sloshing_case(method: str, cg_tol: float):
    s = scenes.sloshing(
        length=0.4,
        depth=0.2,
        l0=0.02,
        motion=Sway(0.01, 6.0),
        method=method,
        probes=[PressureProbe("p", 0.0, 0.1)],
        cg_tol=cg_tol,
    )
    base = dict(
        amplitude=0.01,
        omega=6.0,
        phase=0.3,
        gamma=float(s.params.gamma),
        shift_coefficient=max(float(s.params.shift_coefficient), 0.01),
    )

    def params_of(v):
        m = Sway(v["amplitude"], v["omega"], v["phase"], jnp.asarray(0.0))
        return s.params.replace(
            motion=m, gamma=v["gamma"], shift_coefficient=v["shift_coefficient"]
        )

    def measure(d):
        return jnp.mean((d.probes[:, 0] - 2000.0) ** 2) / 1e6

    return s, base, params_of, measure


def dam_break_case(method: str, cg_tol: float):
    a = 0.146
    s = scenes.dam_break(
        l0=a / 10, method=method, probes=[PressureProbe("p_foot", 0.0, 0.02)], cg_tol=cg_tol
    )
    base = dict(
        gamma=float(s.params.gamma),
        shift_coefficient=max(float(s.params.shift_coefficient), 0.01),
        nu=1e-6,
        g=9.81,
    )

    def params_of(v):
        return s.params.replace(
            gamma=v["gamma"],
            shift_coefficient=v["shift_coefficient"],
            nu=v["nu"],
            gravity=jnp.stack([0.0 * v["g"], -v["g"]]),
        )

    scale = 1000.0 * 9.81 * 2 * a

    def measure(d):
        return jnp.mean((d.probes[:, 0] / scale) ** 2)

    return s, base, params_of, measure


def count_cg_iterations(loss, v0) -> dict:
    """Mean CG iterations per forward solve and per adjoint solve in one value+grad."""
    counts = {"forward": [], "adjoint": []}
    original = pressure.pcg

    def counted(matvec, b, x0, precondition, tol, maxiter):
        x, info = original(matvec, b, x0, precondition, tol, maxiter)
        jax.debug.callback(
            lambda k, cold: counts["adjoint" if cold else "forward"].append(int(k)),
            info.iterations,
            jnp.all(x0 == 0),
        )
        return x, info

    pressure.pcg = counted
    jax.clear_caches()  # retrace the rollout with the counting solver
    try:
        jax.block_until_ready(jax.value_and_grad(loss)(v0))
    finally:
        pressure.pcg = original
        jax.clear_caches()
    return {k: float(np.mean(v)) if v else float("nan") for k, v in counts.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scene", choices=("sloshing", "dam-break"), default="sloshing")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--method", default="sun")
    ap.add_argument("--cg-tol", type=float, default=1e-12)
    args = ap.parse_args()
    case = sloshing_case if args.scene == "sloshing" else dam_break_case
    s, base, params_of, measure = case(args.method, args.cg_tol)
    s = jaxmps.fit_capacities(s, args.steps, params=params_of(base))
    tag = f"{args.scene.replace('-', '_')}_{args.method}"

    def loss_aux(v, checkpoint=None):
        _, d = jaxmps.rollout(s, args.steps, params=params_of(v), checkpoint=checkpoint)
        return measure(d), d.n_surface

    def loss(v, checkpoint=None):
        return loss_aux(v, checkpoint)[0]

    v0 = {k: jnp.asarray(x) for k, x in base.items()}
    grad = jax.jit(jax.grad(loss))(v0)
    f_aux = jax.jit(loss_aux)
    rows = []
    for k in base:
        row = dict(parameter=k, value=base[k], grad=float(grad[k]))
        best = math.inf
        for rel in STEPS_H:
            h = rel * abs(base[k])
            (fp, sp), (fm, sm) = (
                f_aux(dict(v0, **{k: v0[k] + h})),
                f_aux(dict(v0, **{k: v0[k] - h})),
            )
            fd = float(fp - fm) / (2 * h)
            err = abs(fd - float(grad[k])) / max(abs(fd), 1e-30)
            row[f"rel_err_h{rel:g}"] = err
            row[f"switches_h{rel:g}"] = int(np.sum(np.asarray(sp) != np.asarray(sm)))
            best = min(best, err)
        row["best_rel_err"] = best
        rows.append(row)
        print(row, flush=True)
    write_table(f"gradient_check_{tag}", rows)

    cg = count_cg_iterations(loss, v0)
    chunk = max(1, round(math.sqrt(args.steps)))
    while args.steps % chunk:
        chunk -= 1
    fwd = jax.jit(loss)
    vg = jax.jit(jax.value_and_grad(loss))
    vg_ck = jax.jit(jax.value_and_grad(lambda v: loss(v, chunk)))
    timing = []
    for name, f in (
        ("forward", fwd),
        ("value+grad", vg),
        (f"value+grad, checkpoint {chunk}", vg_ck),
    ):
        jax.block_until_ready(f(v0))
        ts = []
        for _ in range(3):
            t0 = time.perf_counter()
            jax.block_until_ready(f(v0))
            ts.append(time.perf_counter() - t0)
        timing.append(dict(run=name, seconds=sorted(ts)[1]))
    for row in timing:
        row["ratio_to_forward"] = row["seconds"] / timing[0]["seconds"]
    timing[0]["cg_iterations_per_solve"] = cg["forward"]
    timing[1]["cg_iterations_per_solve"] = cg["adjoint"]
    timing[1]["note"] = "adjoint solves (from zero)"
    write_table(f"gradient_cost_{tag}", timing)


if __name__ == "__main__":
    main()
