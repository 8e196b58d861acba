"""`jaxmps calibrate`: a twin experiment through a case file from the command line."""

import json

import numpy as np

import jaxmps
from jaxmps.app import casefile, cli

CASE = """\
method = "classic"
l0 = 0.04
t_end = 0.2

[scene]
name = "sloshing"
length = 0.4
depth = 0.2

[motion]
type = "sway"
amplitude = {amplitude}
omega = 6.0

[[probes]]
type = "pressure"
name = "p_left"
x = 0.0
y = 0.08

[[probes]]
type = "pressure"
name = "p_right"
x = 0.4
y = 0.08

[[experiment]]
file = "left.csv"
probe = "p_left"

[[experiment]]
file = "right.csv"
probe = "p_right"
"""


def test_calibrate_command_recovers_a_twin_amplitude(tmp_path, capsys):
    truth = casefile.build_scene(casefile.loads_case(CASE.format(amplitude=0.01), str(tmp_path)))
    n = int(np.ceil(0.2 / float(truth.params.dt)))
    _, diag = jaxmps.rollout(truth, n)
    t = np.asarray(diag.time)
    for k, name in enumerate(("left", "right")):
        rows = np.column_stack([t, np.asarray(diag.probes[:, k])])
        np.savetxt(tmp_path / f"{name}.csv", rows, delimiter=",", header="t,p")
    (tmp_path / "case.toml").write_text(CASE.format(amplitude=0.006))
    argv = [
        "calibrate",
        str(tmp_path / "case.toml"),
        "--fit",
        "motion.amplitude=0.001:0.03",
        "--probe",
        "p_left",
        "--iterations",
        "6",
        "--lr",
        "0.3",
        "--out",
        str(tmp_path / "fit"),
        "--json",
    ]
    assert cli.main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["loss_best"] < 0.2 * summary["loss_start"]
    fitted = summary["values"]["motion.amplitude"]
    assert abs(fitted - 0.01) < 0.5 * abs(0.006 - 0.01)
    right = summary["errors"]["p_right"]  # not fitted: an independent check
    assert not right["fitted"] and right["rms_after"] < right["rms_before"]
    back = casefile.load_case(summary["files"]["case"])
    assert back.motion["amplitude"] == fitted


def test_calibrate_command_explains_missing_fit_and_records(tmp_path):
    (tmp_path / "left.csv").write_text("t,p\n0,1\n0.1,2\n")
    (tmp_path / "right.csv").write_text("t,p\n0,1\n0.1,2\n")
    (tmp_path / "case.toml").write_text(CASE.format(amplitude=0.006))
    path = str(tmp_path / "case.toml")
    for argv, words in (
        (["calibrate", path], "nothing to fit"),
        (["calibrate", path, "--fit", "gamma=0.3"], "KEY=LO:HI"),
        (["calibrate", path, "--fit", "gamma=0:1", "--probe", "nope"], "no measured record"),
    ):
        try:
            cli.main(argv)
        except SystemExit as exc:
            assert words in str(exc)
        else:
            raise AssertionError(f"{argv} was accepted")


def test_calibrate_case_from_python_refuses_before_any_simulation(tmp_path):
    """`jaxmps.app.calibrate_case` is the command's workflow: nothing to fit or no record for the
    named probe is refused with the same words, and nothing is written."""
    import pytest

    (tmp_path / "left.csv").write_text("t,p\n0,1\n0.1,2\n")
    (tmp_path / "right.csv").write_text("t,p\n0,1\n0.1,2\n")
    case = casefile.loads_case(CASE.format(amplitude=0.006), str(tmp_path))
    out = tmp_path / "fit"
    with pytest.raises(ValueError, match="nothing to fit"):
        jaxmps.calibrate_case(case, {}, out=out)
    with pytest.raises(ValueError, match="no measured record for probe"):
        jaxmps.calibrate_case(case, {"gamma": (0.0, 1.0)}, probes=["nope"], out=out)
    assert not out.exists()
