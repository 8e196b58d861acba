"""`jaxmps sweep` and the response-curve post-processing (`jaxmps.post.response`)."""

import csv
import math

import numpy as np
import pytest

from jaxmps.app import cli
from jaxmps.post import response

CASE = """
method = "sun"
l0 = 0.04
t_end = 0.05
[scene]
name = "sloshing"
length = 0.4
depth = 0.2
[motion]
type = "sway"
amplitude = 0.002
period = 0.7
[[probes]]
type = "level"
name = "eta"
x = 0.05
"""


def test_linear_sway_theory_reaches_its_steady_state_and_quasi_static_limit():
    L, h, A = 1.0, 0.5, 0.001
    T1 = response.natural_periods(L, h)[0]
    w = 2 * math.pi / (4 * T1)  # well below resonance
    ramp = 6 * (4 * T1)  # a slow start leaves almost no free oscillation
    x = lambda t: A * np.sin(w * t) * np.where(t < ramp, 0.5 * (1 - np.cos(np.pi * t / ramp)), 1.0)  # noqa: E731
    t = np.linspace(ramp + 2 * 4 * T1, ramp + 4 * 4 * T1, 400)
    eta = response.sway_elevation(0.0, t, x, L, h, period=4 * T1)
    k = lambda n: n * math.pi / L  # noqa: E731
    w2 = lambda n: 9.81 * k(n) * math.tanh(k(n) * h)  # noqa: E731
    gain = sum(4 / (L * k(n) ** 2) * w2(n) / (w2(n) - w**2) for n in range(1, 200, 2))
    steady = -A * w**2 * np.sin(w * t) / 9.81 * gain  # (X''/g) * gain
    np.testing.assert_allclose(eta, steady, atol=0.02 * np.max(np.abs(steady)))
    # as the frequency falls the gain tends to L/2, the tilt of the quasi-static surface
    assert gain == pytest.approx(L / 2, rel=0.1)


def test_probe_statistics_ignore_failed_members():
    t = np.linspace(0, 1, 5)
    values = np.array([[1.0, 2.0, 0.0, 1.0, 1.0], [1.0, np.nan, np.nan, np.nan, np.nan]])
    s = response.probe_statistics(t, values)
    np.testing.assert_allclose(s["peak"], [2.0, 1.0])
    np.testing.assert_allclose(s["amplitude"], [1.0, 0.0])


def test_sweep_writes_one_row_per_member_and_a_plot(tmp_path):
    case = tmp_path / "case.toml"
    case.write_text(CASE)
    out = tmp_path / "out"
    rc = cli.main(
        [
            "sweep",
            str(case),
            "--vary",
            "motion.period=0.5:0.9:3",
            "--vary",
            "gamma=0.1,0.2",
            "--out",
            str(out),
            "--quiet",
            "--no-cache",
        ]
    )
    assert rc == 0
    rows = list(csv.DictReader(open(out / "sweep.csv")))
    assert len(rows) == 6
    assert [float(r["motion.period"]) for r in rows] == pytest.approx(
        [0.5, 0.5, 0.7, 0.7, 0.9, 0.9]
    )
    assert all(r["status"] == "complete" and float(r["eta_amplitude"]) > 0 for r in rows)
    assert (out / "sweep.png").stat().st_size > 0 and (out / "ensemble.h5").exists()


@pytest.mark.parametrize(
    "vary, words",
    [
        ("depth=0.1,0.2", "one program per value"),
        ("motion.omega=5:6:2", "gives period; vary motion.period"),
        ("motion.period=1:2", "LO:HI:N"),
        ("motion.period=0,1", "must be > 0"),
        ("motion.pivot=1,2", "varies one of"),
    ],
)
def test_sweep_refuses_what_one_program_cannot_vary(tmp_path, vary, words):
    case = tmp_path / "case.toml"
    case.write_text(CASE)
    with pytest.raises(SystemExit, match=words):
        cli.main(["sweep", str(case), "--vary", vary, "--out", str(tmp_path / "o"), "--no-cache"])
