"""Time to solution: the adaptive step against the fixed one, same scene, same machine.

    python -m experiments.benchmarks.adaptive_ab [--cases dam_break rest sloshing]
        [--ratios 1 2 3] [--method enhanced] [--tag NAME]

Each case runs with the fixed step (the scene's Courant step) and with the adaptive step at
each ceiling `max_dt_ratio` r (dt <= r dt_ref), in one process, compile excluded: steps (and
those taken again past the Courant limit), run
time per simulated second, its ratio to the fixed run, and the case's accuracy:
- dam_break: Martin & Moyce's a x 2a column at a/20 to t = 0.4 s, the front's RMS error
  after the best time shift (in a);
- rest: a 0.4 m x 0.2 m tank at rest at h/20 for 1 s, the interior pressure noise (RMS of
  p - rho g d over rho g h) and the bottom pressure error;
- sloshing: Faltinsen et al.'s tank (L = 1.74 m, h = 0.6 m, sway 0.032 m at T = 1.3 s) at
  l0 = 0.03 m for 3 s, the RMS difference of the left elevation from the fixed run's, over
  the fixed run's RMS elevation;
- lobovsky: Lobovsky et al.'s H = 0.3 m dam break at l0 = 0.01 m to T = 5.5, the RMS
  difference of the sensor-1 pressure from the fixed run's, over its RMS pressure, and the
  sensor's impact time, first impulse and plateau (validation/dam_break_pressure.py).
record_rms_vs_fixed: the gauge's RMS difference from the fixed run (sloshing, lobovsky).
The row "fixed, rounding twin" is the fixed run with another search look-ahead
(search_lead 0.3): the same neighbour sets listed in another order, so only the rounding of
the sums differs (as in validation/roundoff_band.py); its record_rms_vs_fixed is how far the
record moves under a rounding-level change alone, the band below which no step control can
be told apart from the fixed step. The row "fixed, dt/2" halves the fixed step (dt_ref held,
so the source is the same): record_rms_vs_half is each record's RMS difference from that
refined run, so a step control is judged by how far it moves from the converged record, not
from the fixed run's own time-step error (which record_rms_vs_fixed of "fixed, dt/2" shows).
`--method` runs the cases with another preset than sun (`experiments.REFERENCE_METHOD`).
Writes results/adaptive_ab[_TAG].{md,csv}.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

import jaxmps
from experiments import LATTICE_START, REFERENCE_METHOD
from experiments.benchmarks import write_table
from experiments.validation.dam_break_pressure import impact_metrics
from jaxmps import scenes
from jaxmps.core.motion import Sway
from jaxmps.core.presets import PRESETS
from jaxmps.core.probes import LevelProbe
from jaxmps.post import validation


def _dam_break(**options):
    return scenes.dam_break(l0=0.146 / 20, **options), 0.4


def _rest(**options):
    return scenes.hydrostatic(width=0.4, depth=0.2, l0=0.01, **(LATTICE_START | options)), 1.0


def _sloshing(**options):
    L = 1.74
    s = scenes.sloshing(
        length=L,
        depth=0.6,
        height=1.2,
        l0=0.03,
        motion=Sway(0.032, 2 * math.pi / 1.3),
        probes=[LevelProbe("eta_left", 0.05)],
        **options,
    )
    return s, 3.0


def _lobovsky(**options):
    # to T = 5.5, the end of the plateau: with the fixed step splashes leave the tank at T = 5.8
    return scenes.dam_break_lobovsky(l0=0.01, **options), 5.5 / math.sqrt(9.81 / 0.3)


CASES = {"dam_break": _dam_break, "rest": _rest, "sloshing": _sloshing, "lobovsky": _lobovsky}
# the gauge whose record the adaptive run is compared with the fixed run's, and its zero
RECORDS = {"sloshing": ("eta_left", "first"), "lobovsky": ("sensor1", "zero")}


def _record_rms(name: str, zero: str, r, reference) -> float:
    """RMS difference of gauge `name` of run r from the reference run's, over the reference's
    RMS (about its first value where zero == "first")."""
    a, b = (x.probes[name] for x in (r, reference))
    value = np.interp(b["time"], a["time"], a["value"])
    signal = b["value"] - (b["value"][0] if zero == "first" else 0.0)
    return float(np.sqrt(np.mean((value - b["value"]) ** 2) / np.mean(signal**2)))


def _accuracy(case: str, r, fixed) -> dict:
    if case == "dam_break":
        return {"front_rms_shifted": validation.dam_break_errors(r)["rms_shifted"]}
    if case == "rest":
        e = validation.hydrostatic_errors(r)
        return {
            "noise_rms_rhogh": e["interior_noise"],
            "bottom_p_error": e["bottom_pressure_error"],
        }
    name, zero = RECORDS[case]
    out = {}
    if case == "lobovsky":
        record = r.probes[name]
        T = np.asarray(record["time"]) * math.sqrt(9.81 / 0.3)
        metrics = impact_metrics(T, np.asarray(record["value"]) / (1000.0 * 9.81 * 0.3))
        out = {f"sensor1_{k}": metrics[k] for k in ("impact_T", "impulse", "plateau")}
    out["record_rms_vs_fixed"] = 0.0 if fixed is None else _record_rms(name, zero, r, fixed)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--ratios", nargs="+", type=float, default=[1.0, 2.0, 3.0])
    ap.add_argument(
        "--method", default=None, choices=sorted(PRESETS), help=f"default: {REFERENCE_METHOD}"
    )
    ap.add_argument("--tag", default="")
    args = ap.parse_args()
    preset = dict(method=args.method or REFERENCE_METHOD)
    rows = []
    for case in args.cases:
        fixed = fixed_dt = None
        runs = []
        for ratio in [None, "half", "twin", *args.ratios]:
            adaptive = ratio not in (None, "half", "twin")
            options = dict(max_dt_ratio=ratio) if adaptive else {}
            if ratio == "twin":
                options = dict(search_lead=0.3)
            if ratio == "half":
                options = dict(dt=float(fixed_dt) / 2)
            s, t_end = CASES[case](**preset, **options)
            r = jaxmps.simulate(s, t_end, adaptive=adaptive, progress=False)
            sm = r.summary
            label = {None: "fixed", "half": "fixed, dt/2", "twin": "fixed, rounding twin"}
            row = dict(
                case=case,
                step=f"adaptive r={ratio:g}" if adaptive else label[ratio],
                fluid=s.config.n_fluid,
                steps=sm["steps"],
                retried=sm.get("retried_steps", 0),
                dt_min_ms=1e3 * sm["dt_min"],
                dt_max_ms=1e3 * sm["dt_max"],
                run_s_per_s=sm["run_time_s"] / t_end,
                courant_max=float(r.diagnostics["courant"].max()),
                **_accuracy(case, r, fixed),
            )
            if ratio is None:
                fixed, fixed_dt, base = r, s.params.dt, row["run_s_per_s"]
            row["speedup"] = base / row["run_s_per_s"]
            runs.append(r)
            rows.append(row)
            print(row, flush=True)
        if case in RECORDS:  # every record against the refined run, once it exists
            for row, r in zip(rows[-len(runs) :], runs, strict=True):
                row["record_rms_vs_half"] = _record_rms(*RECORDS[case], r, runs[1])
    write_table("adaptive_ab" + (f"_{args.tag}" if args.tag else ""), rows)


if __name__ == "__main__":
    main()
