"""Calibrating a case file against its measured records: the workflow of `jaxmps calibrate`,
callable from Python.

    summary = jaxmps.calibrate_case(casefile.load_case("lobovsky.toml"),
                                    {"shift_coefficient": (0.002, 0.05)}, probes=["sensor1"])

The case's `[[experiment]]` records (those of the named probes, or all) are the data; the
parameters in `fit` (Params paths or `time_offset`, each with its bounds) are fitted by Adam
through the differentiable rollout (`jaxmps.app.calibrate`). Every probe with a record is
compared before and after the fit, so the probes not fitted are an independent check. Writes
into `out`: history.json, summary.json, calibration.png and fitted.toml (the case with the
fitted values).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable

import numpy as np
import optax

from jaxmps.app import casefile
from jaxmps.app.calibrate import calibrate, check_fit, check_target, simulated_at
from jaxmps.driver.capacities import fit as fit_capacities
from jaxmps.driver.rollout import rollout


def _records(case, names: list[str], probes: list[str] | None, t_from: float, fit: dict):
    """The measured records of the case inside the fitted window, and the probes to fit."""
    refs, problems = casefile.experiment_references(case)
    refs = {k: v for k, v in refs.items() if k in names}
    chosen = list(probes or refs)
    missing = [k for k in chosen if k not in refs]
    if missing or not chosen:
        which = f"for probe(s) {missing}" if missing else "to fit to"
        skipped = "".join(f"; {p}" for p in problems)
        raise ValueError(
            f"no measured record {which}; the case has records for {sorted(refs) or 'none'} "
            f"(add [[experiment]] entries naming a probe){skipped}"
        )
    latest = case.t_end - max(fit.get("time_offset", (0, 0))[1], 0)
    records = {}
    for k, (t, y, _) in refs.items():
        inside = (t >= t_from) & (t <= latest)
        records[k] = (t[inside], y[inside])
    return records, chosen, problems


def _errors(scene, records, fitted, runs, offsets, n_steps, checkpoint, smooth):
    """RMS error of every probe with a record for each run, and the curves to plot."""
    names = [p.name for p in scene.config.probes]
    dt = float(scene.params.dt)
    errors, curves = {}, {k: {"data": records[k]} for k in records}
    for label, params in runs.items():
        _, diag = rollout(scene, n_steps, params=params, checkpoint=checkpoint)
        for k, (t, y) in records.items():
            col = names.index(k)
            sim = np.asarray(simulated_at(diag, col, t, offsets[label], smooth, dt))
            rms = float(np.sqrt(np.mean((sim - y) ** 2)))
            errors.setdefault(k, {"fitted": k in fitted})[f"rms_{label}"] = rms
            errors[k][f"rms_{label}_over_std"] = rms / (float(np.std(y)) or 1.0)
            curves[k][label] = (
                np.asarray(diag.time) - offsets[label],
                np.asarray(diag.probes[:, col]),
            )
    return errors, curves


def calibrate_case(
    case: casefile.Case,
    fit: dict[str, tuple[float, float]],
    *,
    probes: list[str] | None = None,
    out: str | os.PathLike = "results/calibration",
    iterations: int = 20,
    learning_rate: float = 0.1,
    smooth: float | None = None,
    truncate: int | None = None,
    checkpoint: int | None = None,
    t_from: float = 0.0,
    progress=True,
    say: Callable[[str], None] = print,
    starts: int = 1,
) -> dict:
    """Fit `fit` ({key: (low, high)}) of `case` to its records over [t_from, case.t_end];
    returns the summary that is also written to `out`/summary.json (fitted values, losses,
    errors before and after for every probe with a record, the files written). Raises
    ValueError for nothing to fit or no record to fit to (before any simulation), and
    `CalibrationError` when the fit breaks down."""
    if not fit:
        raise ValueError(
            "nothing to fit: give a parameter and its bounds, e.g. "
            "{'shift_coefficient': (0.001, 0.05)} (--fit shift_coefficient=0.001:0.05)"
        )
    scene = casefile.build_scene(case)
    names = [p.name for p in scene.config.probes]
    records, chosen, problems = _records(case, names, probes, t_from, fit)
    check_fit(fit, scene.params)  # before the forward pass that sizes the capacities
    check_target({k: records[k] for k in chosen}, names)
    for p in problems:
        say(f"warning: {p}")
    n_steps = math.ceil(case.t_end / float(scene.params.dt))
    checkpoint = truncate or checkpoint or max(1, round(math.sqrt(n_steps)))
    n_steps = math.ceil(n_steps / checkpoint) * checkpoint
    out = os.fspath(out)
    os.makedirs(out, exist_ok=True)
    say(f"sizing capacities from a forward pass of {n_steps} steps ...")
    scene = fit_capacities(scene, n_steps)
    say(f"fitting {', '.join(fit)} to {', '.join(chosen)} over {n_steps} steps")
    history = os.path.join(out, "history.json")
    result = calibrate(
        scene,
        {k: records[k] for k in chosen},
        fit,
        n_steps=n_steps,
        steps=iterations,
        optimizer=optax.adam(learning_rate),
        checkpoint=None if truncate else checkpoint,
        truncate=truncate,
        smooth=smooth,
        progress=progress,
        out=history,
        starts=starts,
    )
    offsets = {
        "before": 0.5 * sum(fit["time_offset"]) if "time_offset" in fit else 0.0,
        "after": result.time_offset,
    }
    runs = {"before": scene.params, "after": result.params}
    errors, curves = _errors(scene, records, chosen, runs, offsets, n_steps, checkpoint, smooth)
    from jaxmps.post import plotting  # matplotlib, only when a figure is drawn

    figure = plotting.calibration_plot(result.history, curves, os.path.join(out, "calibration.png"))
    fitted_case = casefile.write_case(
        casefile.apply_fitted(case, result.values), os.path.join(out, "fitted.toml")
    )
    summary = dict(
        values=result.values,
        start={k: result.history[0][k] for k in fit},
        loss_start=result.history[0]["loss"],
        loss_best=min(h["loss"] for h in result.history),
        iterations=len(result.history) - 1,
        seconds=sum(h["seconds"] for h in result.history),
        n_steps=n_steps,
        checkpoint=checkpoint,
        truncate=truncate,
        errors=errors,
        files={
            "history": history,
            "figure": figure,
            "case": fitted_case,
            "summary": os.path.join(out, "summary.json"),
        },
    )
    with open(summary["files"]["summary"], "w") as f:
        json.dump(summary, f, indent=2)
    return summary
