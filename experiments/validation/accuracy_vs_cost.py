"""Error against run time: the classic and sun presets at several resolutions.

    python -m experiments.validation.accuracy_vs_cost [--case dam_break hydrostatic sloshing
        lobovsky]
                                           [--method classic sun] [--redo]

Cases and their error measures (each against an independent reference):
  dam_break    surge front vs Martin & Moyce (1952), RMS of Z after the best time shift
               (raw RMS also recorded), l0 = a/10, a/15, a/20, a/30, a/40, t = 0.3 s;
  hydrostatic  tank 0.4 x 0.2 m at rest for 1 s, |bottom pressure error| vs rho g h (the
               interior noise also recorded), l0 = h/10, h/15, h/20, h/30, h/40;
  sloshing     free first mode of a 0.4 x 0.2 m tank (initial wave 0.02 L, 3 periods), period
               vs linear theory (damped-sine fit of the centre of mass, as
               experiments/validation/sloshing_free.py), l0 = L/20, L/40, L/60, L/80;
  lobovsky     Lobovsky et al. (2014) H = 0.3 m, sensor 1: |impact time error| relative to the
               measured one (the plateau error also recorded), l0 = 0.01 m (0.005 with --fine;
               the geometry needs l0 = 0.01/n, and 0.005 costs ~10 min per preset here).
Every run records particles, steps, compile time (separate), run time and time per
particle-step. Rows are appended to experiments/validation/results/accuracy_vs_cost.csv as they
finish,
and cases already there are skipped (restartable; --redo recomputes). Then the Markdown table,
the observed convergence order (least-squares slope of log error against log l0 per case and
preset) and the log-log plot of error against run time (Pareto front) are written.
"""

from __future__ import annotations

import argparse
import csv
import math
import os

import matplotlib
import numpy as np

import jaxmps
from experiments import LATTICE_START
from experiments.validation import RESULTS, write_table
from experiments.validation.sloshing_free import fit_damped_sine
from jaxmps import scenes
from jaxmps.post import validation

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

CSV = os.path.join(RESULTS, "accuracy_vs_cost.csv")
A = 0.146
RHO, G = 1000.0, 9.81


def dam_break(method, n):
    s = scenes.dam_break(l0=A / n, method=method)
    r = jaxmps.simulate(s, 0.3, progress=False, save_every=5)
    e = validation.dam_break_errors(r)
    return s, r, e["rms_shifted"], dict(error_raw=e["rms_raw"])


def hydrostatic(method, n):
    s = scenes.hydrostatic(width=0.4, depth=0.2, l0=0.2 / n, method=method, **LATTICE_START)
    r = jaxmps.simulate(s, 1.0, progress=False)
    e = validation.hydrostatic_errors(r)
    return s, r, abs(e["bottom_pressure_error"]), dict(noise=e["interior_noise"])


def sloshing(method, n):
    L = 0.4
    s = scenes.sloshing(length=L, depth=0.2, l0=L / n, initial_wave=0.02 * L, method=method)
    w1 = s.meta["omega1"]
    r = jaxmps.simulate(s, 3 * 2 * math.pi / w1, progress=False, save_every=4)
    x_cm = r.positions[:, r.kinds == jaxmps.FLUID, 0].mean(axis=1)
    omega, zeta = fit_damped_sine(r.times, x_cm, w1)
    return s, r, abs(w1 / omega - 1), dict(damping_ratio=zeta)


def lobovsky(method, n):
    from dam_break_pressure import impact_metrics

    H = 0.3
    s = scenes.dam_break_lobovsky(l0=0.01 / n, method=method)
    scale = math.sqrt(G / H)
    r = jaxmps.simulate(s, 6.2 / scale, progress=False)
    sim = r.probes["sensor1"]
    m_sim = impact_metrics(sim["time"] * scale, sim["value"] / (RHO * G * H))
    data = np.loadtxt(
        os.path.join(
            os.path.dirname(RESULTS), "cases", "data", "lobovsky_2014", "pressure_H300_sensor_1.dat"
        )
    )
    m_exp = impact_metrics(data[:, 0], data[:, 1])
    err = abs(m_sim["impact_T"] - m_exp["impact_T"]) / m_exp["impact_T"]
    return s, r, err, dict(plateau_error=m_sim["plateau"] / m_exp["plateau"] - 1)


CASES = {
    "dam_break": (dam_break, [10, 15, 20, 30, 40], "a/{}"),
    "hydrostatic": (hydrostatic, [10, 15, 20, 30, 40], "h/{}"),
    "sloshing": (sloshing, [20, 40, 60, 80], "L/{}"),
    "lobovsky": (lobovsky, [1], "0.01/{}"),
}


def load_rows() -> list[dict]:
    if not os.path.exists(CSV):
        return []
    with open(CSV) as f:
        return list(csv.DictReader(f))


def append_row(row: dict) -> None:
    rows = load_rows() + [{k: str(v) for k, v in row.items()}]
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with open(CSV, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)


def convergence_orders(rows: list[dict]) -> list[dict]:
    out = []
    for case in dict.fromkeys(r["case"] for r in rows):
        for method in dict.fromkeys(r["method"] for r in rows):
            sel = [r for r in rows if r["case"] == case and r["method"] == method]
            sel = [r for r in sel if float(r["error"]) > 0]
            if len(sel) < 3:
                continue
            x = np.log([float(r["l0"]) for r in sel])
            y = np.log([float(r["error"]) for r in sel])
            slope = float(np.polyfit(x, y, 1)[0])
            out.append(dict(case=case, method=method, resolutions=len(sel), observed_order=slope))
    return out


def plot(rows: list[dict]) -> str:
    cases = list(dict.fromkeys(r["case"] for r in rows))
    fig, axes = plt.subplots(1, len(cases), figsize=(3.6 * len(cases), 3.3), squeeze=False)
    for ax, case in zip(axes[0], cases, strict=True):
        for method, marker in (("classic", "s"), ("sun", "o")):
            sel = [r for r in rows if r["case"] == case and r["method"] == method]
            if not sel:
                continue
            t = [float(r["run_s"]) for r in sel]
            e = [max(float(r["error"]), 1e-6) for r in sel]
            ax.loglog(t, e, marker + "-", label=method)
            for r, ti, ei in zip(sel, t, e, strict=True):
                ax.annotate(r["resolution"], (ti, ei), fontsize=6)
        ax.set(xlabel="run time [s]", ylabel="error", title=case)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.tight_layout()
    path = os.path.join(RESULTS, "accuracy_vs_cost.png")
    fig.savefig(path, dpi=120)
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--case", nargs="+", default=list(CASES))
    ap.add_argument("--method", nargs="+", default=["classic", "sun"])
    ap.add_argument("--fine", action="store_true", help="also Lobovsky at l0 = 0.005 m")
    ap.add_argument("--redo", action="store_true")
    args = ap.parse_args()
    if args.redo and os.path.exists(CSV):
        os.remove(CSV)
    done = {(r["case"], r["method"], r["resolution"]) for r in load_rows()}
    for case in args.case:
        fn, resolutions, label = CASES[case]
        if case == "lobovsky" and args.fine:
            resolutions = [1, 2]
        for n in resolutions:
            for method in args.method:
                key = (case, method, label.format(n))
                if key in done:
                    continue
                try:
                    s, r, err, extra = fn(method, n)
                except (ValueError, jaxmps.SimulationError) as exc:
                    print(f"{key}: {exc}", flush=True)
                    continue
                steps = r.summary["steps"]
                row = dict(
                    case=case,
                    method=method,
                    resolution=label.format(n),
                    l0=s.config.l0,
                    particles=s.config.n_total,
                    fluid=s.config.n_fluid,
                    steps=steps,
                    compile_s=r.summary["compile_time_s"],
                    run_s=r.summary["run_time_s"],
                    us_per_particle_step=1e6 * r.summary["run_time_s"] / (steps * s.config.n_total),
                    error=err,
                    **extra,
                )
                append_row(row)
                print(row, flush=True)
    rows = load_rows()
    table = [
        {
            k: (float(v) if v and k not in ("case", "method", "resolution") else v)
            for k, v in r.items()
        }
        for r in rows
    ]
    for r in table:
        for k in ("particles", "fluid", "steps"):
            r[k] = int(r[k])
    write_table("accuracy_vs_cost", table)
    # write_table rewrote the CSV from the same rows: nothing is lost
    write_table("accuracy_vs_cost_order", convergence_orders(rows))
    print(plot(rows))


if __name__ == "__main__":
    main()
