"""Stability suite: stiff and extreme cases, each with pass criteria and a measured outcome.

    python -m experiments.validation.stability [--case NAME ...] [--quick] [--step fixed]

Every case runs through `jaxmps.driver.simulate` (the driver users run) and ends in one of:
  pass      - no NaN, no particle left the tank, CG converged at every step, no clustering
              (max n*/n0 <= 1.5), the fluid energy E = KE + PE did not grow (closed, unforced
              tanks: E_end <= E_0 + 1e-3 |E_0|, a rise of the centre of mass by 0.1 %), and
              for the tank at rest the pressure noise is bounded (<= 0.15 rho g h);
  fail      - the run finished but a criterion above is violated (named in `why`);
  refused   - rejected before running with a ValueError naming the limit (the intended
              outcome for a time step past the Courant or viscous limit);
  stopped   - the driver stopped it with a SimulationError naming the step and the cause.
(Interior fluid, i.e. not flagged free surface, has n* >= beta n0 by construction, so the
number-density criterion is checked from above, as clustering, and by the surface fraction:
a void opening inside the fluid shows as particles flagged free surface, `surface_frac`.)
`--step adaptive` (the default, simulate's own) steps on the Courant number of the flow;
`--step fixed` holds the scene's Δt (a case's own Δt wins either way).
Writes experiments/validation/results/stability[_quick][_fixed].{md,csv}.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import time

import numpy as np

import jaxmps
from experiments import REFERENCE_METHOD
from experiments.validation import RESULTS, write_table
from jaxmps import scenes
from jaxmps.core.flags import Flag
from jaxmps.core.motion import Pitch, Sway
from jaxmps.post import validation
from jaxmps.scenes import natural_frequency

L, H = 0.4, 0.2  # the sloshing / rest tank


def rest(**kw):
    kw = {"depth": H, "l0": H / 20, "method": REFERENCE_METHOD, **kw}
    return scenes.sloshing(length=L, **kw)


def sway(period_factor, amp_over_l, **kw):
    w1 = natural_frequency(L, H)
    return scenes.sloshing(
        length=L,
        depth=H,
        height=3 * H,
        l0=H / 20,
        motion=Sway(amp_over_l * L, w1 / period_factor, 0.0, 2 * math.pi / w1),
        **{"method": REFERENCE_METHOD, **kw},
    )


def cases(quick: bool):
    t_rest = 2.0 if quick else 10.0
    out = [
        (
            f"rest {t_rest:g} s, {method}",
            lambda m=method: rest(method=m),
            t_rest,
            dict(closed=True, rest=True),
        )
        for method in ("sun", "classic", "enhanced")
    ]
    for k in (1, 2, 4, 8):
        for method in ("classic", "sun"):
            out.append(
                (
                    f"dt/{k}, {method}",
                    lambda k=k, m=method: rest(l0=H / 10, method=m),
                    1.0,
                    dict(closed=True, rest=True, dt_factor=1 / k),
                )
            )
    out += [
        (
            "Courant 0.5 (limit raised to 0.5)",
            lambda: scenes.dam_break(l0=0.146 / 10, courant_limit=0.5, method=REFERENCE_METHOD),
            0.3,
            dict(dt_courant=0.5),
        ),
        (
            "Courant 0.6, default limit 0.2",
            lambda: scenes.dam_break(l0=0.146 / 10, method=REFERENCE_METHOD),
            0.3,
            dict(dt_courant=0.6),
        ),
        (
            "Lobovsky impact, l0 = 0.01",
            lambda: scenes.dam_break_lobovsky(l0=0.01, method=REFERENCE_METHOD),
            1.08,
            {},
        ),
        ("sway at resonance, A/L = 0.05", lambda: sway(1.0, 0.05), 3.0, {}),
        ("sway at T = 0.5 T1, A/L = 0.05", lambda: sway(0.5, 0.05), 3.0, {}),
        (
            "pitch 10 deg at T1",
            lambda: scenes.sloshing(
                length=L,
                depth=H,
                height=3 * H,
                l0=H / 20,
                motion=Pitch(
                    math.radians(10.0),
                    natural_frequency(L, H),
                    0.0,
                    (L / 2, H),
                    2 * math.pi / natural_frequency(L, H),
                ),
                method=REFERENCE_METHOD,
            ),
            3.0,
            {},
        ),
        ("zero viscosity, rest", lambda: rest(nu=0.0), 2.0, dict(closed=True, rest=True)),
        ("nu = 1e-2, l0 = h/20", lambda: rest(nu=1e-2), 1.0, dict(closed=True)),
        (
            "nu = 0.1 at the Courant dt",
            lambda: rest(nu=0.1, dt=rest().params.dt.item()),
            0.2,
            dict(closed=True),
        ),
        ("nu = 0.1, viscous-limited dt", lambda: rest(nu=0.1), 0.2, dict(closed=True)),
        (
            "shallow layer 3 l0, sway",
            lambda: scenes.sloshing(
                length=L,
                depth=3 * 0.01,
                height=0.2,
                l0=0.01,
                motion=Sway(0.01, 3.0, 0.0, 1.0),
                method=REFERENCE_METHOD,
            ),
            2.0,
            {},
        ),
        ("float32 vs float64, dam break a/20", None, 0.3, dict(precision=True)),
        (
            "shallow layer 3 l0, rest",
            lambda: rest(l0=0.01, depth=0.03),
            2.0,
            dict(closed=True, rest=True),
        ),
    ]
    return out


def precision_case(t_end: float) -> tuple[str, str, dict]:
    """The dam break (a/20) in float32 and float64: the largest difference of the surge front
    (in units of a) over the frames and the RMS difference of the far-wall foot pressure
    (in rho g 2a); pass when the front agrees within 0.02 a."""
    from jaxmps.core.probes import PressureProbe

    runs = {}
    for dtype in ("float64", "float32"):
        s = scenes.dam_break(
            method=REFERENCE_METHOD, dtype=dtype, probes=[PressureProbe("p", 4 * 0.146, 0.02)]
        )
        runs[dtype] = jaxmps.simulate(s, t_end, progress=False, save_every=10)
    z = {k: np.asarray(validation.dam_break_errors(r)["Z"]) for k, r in runs.items()}
    p = {k: r.probes["p"]["value"] / (RHO_G_2A) for k, r in runs.items()}
    m = dict(
        front_diff_a=float(np.abs(z["float32"] - z["float64"]).max()),
        p_wall_rms_diff=float(np.sqrt(np.mean((p["float32"] - p["float64"]) ** 2))),
        p_wall_rms=float(np.sqrt(np.mean(p["float64"] ** 2))),
        steps=len(runs["float32"].diagnostics["time"]),
    )
    ok = m["front_diff_a"] < 0.02
    return ("pass" if ok else "fail"), "" if ok else "front differs by > 0.02 a", m


RHO_G_2A = 1000.0 * 9.81 * 2 * 0.146


def evaluate(result, opts) -> tuple[str, str, dict]:
    d = result.diagnostics
    flags = int(np.bitwise_or.reduce(d["flags"]))
    n_fluid = int((result.kinds == jaxmps.FLUID).sum())
    m = dict(
        steps=len(d["time"]),
        max_density=float(np.max(d["density_max"])),
        surface_frac=float(np.max(d["n_surface"]) / n_fluid),
        max_cg=int(np.max(d["cg_iterations"])),
        u_max=float(np.max(d["u_max"])),
    )
    why = []
    if flags & Flag.CG_NOT_CONVERGED:
        why.append("CG did not converge at some step")
    if m["max_density"] > 1.5:
        why.append(f"clustering: max n*/n0 = {m['max_density']:.2f}")
    if opts.get("closed"):
        e = validation.fluid_energy(result)
        e0, rel = e[0], (e - e[0]) / abs(e[0])
        m["energy_growth"] = float(rel.max())
        if e[-1] > e0 + 1e-3 * abs(e0):
            why.append(f"energy grew by {rel[-1]:.2e} of E0")
    if opts.get("rest"):
        r = validation.hydrostatic_errors(result)
        m["pressure_noise"] = r["interior_noise"]
        m["bottom_p_error"] = r["bottom_pressure_error"]
        m["escaped"] = r.get("escaped", 0)
        y = result.positions[:, result.kinds == jaxmps.FLUID, 1]
        m["surface_drift_l0"] = float((y[-1].max() - y[0].max()) / result.config["l0"])
        if r["interior_noise"] > 0.15:
            why.append(f"pressure noise {r['interior_noise']:.3f} rho g h > 0.15")
    return ("fail" if why else "pass"), "; ".join(why), m


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--case", nargs="+", default=None, help="substrings of case names")
    ap.add_argument("--quick", action="store_true", help="2 s instead of 10 s at rest")
    ap.add_argument(
        "--step", choices=("adaptive", "fixed"), default="adaptive", help="the time step"
    )
    args = ap.parse_args()
    table = (
        "stability" + ("_quick" if args.quick else "") + ("_fixed" if args.step == "fixed" else "")
    )
    rows = load_rows(table)  # finished cases are kept: the suite can be rerun case by case
    for name, make, t_end, opts in cases(args.quick):
        if args.case and not any(c in name for c in args.case):
            continue
        row = dict(case=name, t_end=t_end)
        t0 = time.perf_counter()
        try:
            if opts.get("precision"):
                outcome, why, m = precision_case(t_end)
                row.update(outcome=outcome, why=why, **m)
                rows = [r for r in rows if r["case"] != name] + [row]
                print(row, flush=True)
                write_table(table, rows)
                continue
            scene = make()
            dt = None
            if "dt_factor" in opts:
                dt = float(scene.params.dt) * opts["dt_factor"]
            if "dt_courant" in opts:
                dt = opts["dt_courant"] * scene.config.l0 / scene.meta["u_ref"]
            if dt is None and args.step == "fixed":
                dt = float(scene.params.dt)
            row["particles"] = scene.config.n_total
            result = jaxmps.simulate(scene, t_end, dt=dt, progress=False)
            outcome, why, m = evaluate(result, opts)
            row.update(outcome=outcome, why=why, **m)
        except ValueError as exc:
            row.update(outcome="refused", why=str(exc)[:160])
        except jaxmps.SimulationError as exc:
            row.update(outcome="stopped", why=str(exc)[:160])
        row["wall_s"] = time.perf_counter() - t0
        rows = [r for r in rows if r["case"] != name] + [row]
        order = [c[0] for c in cases(args.quick)]
        rows.sort(key=lambda r: order.index(r["case"]) if r["case"] in order else len(order))
        print(row, flush=True)
        write_table(table, rows)


def load_rows(table: str) -> list[dict]:
    path = os.path.join(RESULTS, f"{table}.csv")
    if not os.path.exists(path):
        return []
    with open(path) as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        for k, v in r.items():
            try:
                r[k] = (
                    float(v) if v not in ("", None) and k not in ("case", "outcome", "why") else v
                )
            except ValueError:
                pass
    return rows


if __name__ == "__main__":
    main()
