"""Ablation of the Sun et al. modifications: classic, classic + each one alone, and all four.

    python -m experiments.validation.ablation [--t-hydro 2] [--dt-factors 1 2 4] [--variants ...]

For every variant:
- tank at rest (0.4 m x h = 0.2 m, l0 = h/20) for t-hydro seconds at dt, dt/2, dt/4: RMS of
  (p - rho g (h - y)) / (rho g h) over interior fluid particles, averaged over the second half,
  and the standard deviation in time of the pressure of the bottom wall particle at mid-tank;
- dam break (a/20, 0.4 s): surge-front RMS against Martin & Moyce (raw, shifted) and the
  pressure history of the far-wall particle nearest y = 0.03 m: its peak and its
  high-frequency content, RMS of (p - moving average over 0.01 s), both over rho g 2a;
- time per step.
Writes experiments/validation/results/ablation_{hydrostatic,dam_break}.{md,csv} and
ablation_fields.png.
"""

from __future__ import annotations

import argparse
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import jaxmps  # noqa: E402
from experiments import LATTICE_START
from experiments.validation import RESULTS, write_table
from jaxmps import scenes  # noqa: E402
from jaxmps.core import presets  # noqa: E402
from jaxmps.post import validation  # noqa: E402

RHO, G = 1000.0, 9.81
VARIANTS = {
    "classic": {},
    "+mixed": {"source": "mixed"},
    "+neumann": {"wall_condition": "neumann"},
    "+shifting": {"shifting": True},
    "+fine": {"neighbor_search": "fine"},
    "sun": "sun",
}


def method(name: str) -> dict:
    spec = VARIANTS[name]
    if spec == "sun":
        return presets.sun()
    out = presets.classic()
    sun = presets.sun()
    for key in spec:  # switch one modification on, with the sun preset's settings for it
        out[key] = spec[key]
        for dep in presets.DEPENDS.get(key, ()):
            out[dep] = sun[dep]
    return out


def hydrostatic_case(m: dict, t_end: float, factor: int) -> dict:
    s = scenes.hydrostatic(width=0.4, depth=0.2, l0=0.01, method=m, **LATTICE_START)
    dt = float(s.params.dt) / factor
    r = jaxmps.simulate(s, t_end, dt=dt, progress=False, save_every=5 * factor)
    e = validation.hydrostatic_errors(r)
    x = r.positions[0]
    wall = np.flatnonzero(r.kinds == jaxmps.WALL)
    probe = wall[np.argmin(np.hypot(x[wall, 0] - 0.2, x[wall, 1] + 0.005))]
    late = r.times >= 0.5 * r.times[-1]
    return dict(
        noise_rms=e["interior_noise"],
        bottom_std=float(r.pressures[late, probe].std() / (RHO * G * 0.2)),
        bottom_mean_error=float(r.pressures[late, probe].mean() / (RHO * G * 0.205) - 1),
        max_u=e["max_speed"],
        ms_per_step=1e3 * r.summary["time_per_step_s"],
        result=r,
    )


def dam_break_case(m: dict) -> dict:
    s = scenes.dam_break(l0=0.146 / 20, method=m)
    r = jaxmps.simulate(s, 0.4, progress=False, save_every=1)
    e = validation.dam_break_errors(r)
    x = r.positions[0]
    wall = np.flatnonzero((r.kinds == jaxmps.WALL) & (x[:, 0] > s.meta["tank_width"]))
    probe = wall[np.argmin(np.abs(x[wall, 1] - 0.03))]
    p = r.pressures[:, probe]
    dt = float(r.times[1] - r.times[0])
    k = max(1, round(0.01 / dt))
    smooth = np.convolve(p, np.ones(k) / k, mode="same")
    inner = slice(k, len(p) - k)
    return dict(
        front_rms_raw=e["rms_raw"],
        front_rms_shifted=e["rms_shifted"],
        shift=e["shift"],
        wall_p_max_rhog2a=float(p.max() / (RHO * G * 0.292)),
        wall_p_hf_rms=float(np.sqrt(np.mean((p - smooth)[inner] ** 2)) / (RHO * G * 0.292)),
        ms_per_step=1e3 * r.summary["time_per_step_s"],
        result=r,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--t-hydro", type=float, default=2.0)
    ap.add_argument("--dt-factors", type=int, nargs="+", default=[1, 2, 4])
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS))
    ap.add_argument("--skip-dam-break", action="store_true")
    ap.add_argument("--tag", default="", help="suffix of the output files (for parallel runs)")
    args = ap.parse_args()
    hydro, dam, fields = [], [], {}
    for name in args.variants:
        m = method(name)
        for f in args.dt_factors:
            try:
                out = hydrostatic_case(m, args.t_hydro, f)
            except jaxmps.SimulationError as exc:
                hydro.append(dict(variant=name, dt=f"dt/{f}", status=f"failed: {exc}"[:80]))
                print(hydro[-1], flush=True)
                continue
            r = out.pop("result")
            if f == 1:
                fields[name] = r
            hydro.append(dict(variant=name, dt=f"dt/{f}", **out, status="ok"))
            print(hydro[-1], flush=True)
        if not args.skip_dam_break:
            try:
                out = dam_break_case(m)
                out.pop("result")
                dam.append(dict(variant=name, **out, status="ok"))
            except jaxmps.SimulationError as exc:
                dam.append(dict(variant=name, status=f"failed: {exc}"[:80]))
            print(dam[-1], flush=True)
    write_table("ablation_hydrostatic" + args.tag, hydro)
    if dam:
        write_table("ablation_dam_break" + args.tag, dam)
    if fields:
        fig, axes = plt.subplots(1, len(fields), figsize=(3.3 * len(fields), 2.4), squeeze=False)
        for ax, (name, r) in zip(axes[0], fields.items(), strict=True):
            fl = r.kinds == jaxmps.FLUID
            x, p = r.positions[-1, fl], r.pressures[-1, fl]
            ax.scatter(*x.T, c=p, s=3, vmin=0, vmax=RHO * G * 0.2, cmap="viridis")
            ax.set_title(f"{name}, t = {r.times[-1]:.1f} s", fontsize=8)
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
        fig.tight_layout()
        fig.savefig(os.path.join(RESULTS, f"ablation_fields{args.tag}.png"), dpi=120)
    print("hydrostatic noise at dt/4 over dt:")
    for name in args.variants:
        rows = {r["dt"]: r for r in hydro if r["variant"] == name and r["status"] == "ok"}
        if "dt/1" in rows and "dt/4" in rows:
            print(f"  {name}: {rows['dt/4']['noise_rms'] / rows['dt/1']['noise_rms']:.2f}")


if __name__ == "__main__":
    main()
