"""The quick form of the validation suite (`python -m experiments.validation --quick`): every
script runs from the repository root as a module, writes its table, and its coarsest case
lands where the physics puts it."""

import csv
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).parents[1]


def rows(folder: pathlib.Path, name: str) -> list[dict]:
    with open(folder / f"{name}.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_quick_validation_runs_every_case_and_writes_its_tables(tmp_path):
    done = subprocess.run(
        [sys.executable, "-m", "experiments.validation", "--quick", "--results", str(tmp_path)],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    hydro = rows(tmp_path, "hydrostatic")[0]
    # a tank at rest at h/10 for 0.3 s: bottom pressure within 5 % of rho g h
    assert abs(float(hydro["bottom_p_error"])) < 0.05
    every = {r["save_every"]: r for r in rows(tmp_path, "tank_every_step")}
    # the tank at rest from its rest state, a frame at every step: the first step's frame
    # hydrostatic (from the lattice 0.1 rho g h low), no frame above 0.1 rho g h
    assert float(every["1"]["first_frame_rms"]) < 0.01
    assert int(every["1"]["frames_above_0_1"]) == 0
    front = rows(tmp_path, "dam_break_front")[0]
    # the surge front of Martin & Moyce at a/10 within 0.1 a RMS after the best time shift
    assert float(front["rms_shifted"]) < 0.1
    slosh = rows(tmp_path, "sloshing_free_sun_L20")[0]
    # the first sloshing mode at L/20 within 15 % of linear theory's period
    assert abs(float(slosh["period_error"])) < 0.15
    assert (tmp_path / "sloshing_forced_faltinsen_sun.csv").exists()
