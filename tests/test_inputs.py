"""Bad input is refused at the boundary with a message that says what to change, before
anything is opened or written."""

import math
import subprocess
import sys

import h5py
import numpy as np
import pytest

import jaxmps
from jaxmps import scenes
from jaxmps.app import casefile, cli
from jaxmps.core.probes import PressureProbe
from jaxmps.driver import io


@pytest.fixture(scope="module")
def tank():
    return scenes.hydrostatic(l0=0.05, settle=0)


@pytest.mark.parametrize(
    "key, value, words",
    [
        ("rho", 0.0, "rho must be finite and > 0"),
        ("rho", -1000.0, "rho must be finite and > 0"),
        ("nu", -1.0, "nu must be finite and >= 0"),
        ("gravity", math.nan, "gravity must be finite"),
        ("gamma", -0.1, "gamma must be finite and >= 0"),
        ("courant_limit", -1.0, "courant_limit must lie in"),
        ("collision_restitution", 2.0, "collision_restitution must lie in [0, 1]"),
    ],
)
def test_physically_meaningless_scene_options_are_refused(key, value, words):
    with pytest.raises(ValueError, match=words.replace("[", r"\[").replace("]", r"\]")):
        scenes.hydrostatic(l0=0.05, **{key: value})


@pytest.mark.parametrize(
    "kwargs, error, words",
    [
        (dict(t_end=math.nan), ValueError, "t_end must be a finite number of seconds > 0"),
        (dict(t_end=-1.0), ValueError, "t_end must be a finite number"),
        (dict(t_end=0.1, save_every=0.01), TypeError, "number of steps between frames"),
        (dict(t_end=0.1, save_every=0), ValueError, "save_every must be >= 1"),
        (dict(t_end=0.1, save_every=-3), ValueError, "save_every must be >= 1"),
        (dict(t_end=0.1, save_every="5"), TypeError, "save_every must be an int"),
        (dict(t_end=0.1, dt=math.inf), ValueError, "dt must be a finite number"),
    ],
)
def test_bad_run_arguments_are_refused_before_the_result_file_is_touched(
    tank, tmp_path, kwargs, error, words
):
    """A previous run's file in `out` survives a refused call unchanged."""
    out = tmp_path / "run"
    jaxmps.simulate(tank, 0.02, out=out, progress=False)
    before = (out / "result.h5").read_bytes()
    with pytest.raises(error, match=words):
        jaxmps.simulate(tank, out=out, progress=False, **kwargs)
    assert (out / "result.h5").read_bytes() == before
    with h5py.File(out / "result.h5", "r") as f:
        assert f.attrs["status"] == "complete"


def test_an_output_path_that_is_a_file_is_refused(tank, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("keep me")
    for out in (blocker, blocker / "run"):
        with pytest.raises(ValueError, match="file"):
            jaxmps.simulate(tank, 0.02, out=out, progress=False)
    assert blocker.read_text() == "keep me"


@pytest.mark.parametrize(
    "n, kwargs, words",
    [
        (2.5, {}, "n_steps must be an int >= 1"),
        (-1, {}, "n_steps must be an int >= 1"),
        (0, {}, "n_steps must be an int >= 1"),
        (10, dict(checkpoint=3), "checkpoint = 3 must divide n_steps = 10"),
        (10, dict(truncate=0), "truncate must be an int >= 1"),
    ],
)
def test_rollout_refuses_step_counts_it_cannot_run(tank, n, kwargs, words):
    with pytest.raises(ValueError, match=words):
        jaxmps.rollout(tank, n, **kwargs)


def test_a_second_run_into_the_same_directory_is_refused_and_the_first_is_kept(tank, tmp_path):
    out = tmp_path / "run"
    jaxmps.simulate(tank, 0.02, out=out, progress=False)
    before = (out / "result.h5").read_bytes()
    with pytest.raises(io.ResultExistsError, match="already holds a run.*--overwrite"):
        jaxmps.simulate(tank, 0.01, out=out, progress=False)
    assert (out / "result.h5").read_bytes() == before
    jaxmps.simulate(tank, 0.01, out=out, progress=False, overwrite=True)
    assert io.load(out / "result.h5").times[-1] < 0.02


def test_a_result_file_open_in_another_process_is_never_truncated(tank, tmp_path):
    """A run still writing (here: another process holding the file open) keeps its file,
    even against overwrite=True."""
    out = tmp_path / "busy"
    jaxmps.simulate(tank, 0.02, out=out, progress=False)
    path = out / "result.h5"
    before = io.load(path)
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            f"import h5py, time; f = h5py.File({str(path)!r}, 'r+'); "
            "print('open', flush=True); time.sleep(60)",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "open"
        with pytest.raises(io.ResultExistsError, match="open in another process"):
            jaxmps.simulate(tank, 0.01, out=out, progress=False, overwrite=True)
    finally:
        holder.kill()
        holder.wait()
    after = io.load(path)  # the holder's open marks the superblock; the run's content stays
    assert after.status == before.status == "complete"
    np.testing.assert_array_equal(after.times, before.times)
    np.testing.assert_array_equal(after.pressures, before.pressures)


def test_the_cli_refuses_an_occupied_output_directory_unless_told(tmp_path, capsys):
    out = str(tmp_path / "cli")
    args = ["run", "hydrostatic", "--l0", "0.05", "--t-end", "0.01", "--out", out, "--quiet"]
    assert cli.main(args) == 0
    assert cli.main(args) == 1
    assert "already holds a run" in capsys.readouterr().err
    assert cli.main([*args, "--overwrite"]) == 0


@pytest.mark.parametrize("content", [b"", b"not an hdf5 file\n", "truncated"])
def test_unreadable_result_files_are_explained_not_tracebacks(tank, tmp_path, capsys, content):
    path = tmp_path / "result.h5"
    if content == "truncated":
        jaxmps.simulate(tank, 0.02, out=tmp_path / "whole", progress=False)
        content = (tmp_path / "whole" / "result.h5").read_bytes()[:3000]
    path.write_bytes(content)
    with pytest.raises(io.ResultFileError, match="not a readable HDF5 file"):
        io.load(path)
    assert cli.main(["plot", str(path)]) == 1
    assert "not a readable HDF5 file" in capsys.readouterr().err
    assert cli.main(["run", "--resume", str(tmp_path)]) == 1


def test_a_corrupted_frame_fails_its_checksum_instead_of_giving_wrong_numbers(
    tank, tmp_path, capsys
):
    jaxmps.simulate(tank, 0.02, out=tmp_path, progress=False)
    path = tmp_path / "result.h5"
    assert np.all(np.isfinite(io.load(path).pressures))
    with h5py.File(path, "r") as f:
        ds = f["frames/pressure"]
        assert ds.fletcher32 and f["frames/position"].fletcher32
        assert f["diagnostics/cg_iterations"].fletcher32
        chunk = ds.id.get_chunk_info(1)  # the second frame's bytes in the file
    raw = bytearray(path.read_bytes())
    middle = chunk.byte_offset + chunk.size // 2
    raw[middle : middle + 8] = bytes(b ^ 0xFF for b in raw[middle : middle + 8])
    path.write_bytes(bytes(raw))
    with pytest.raises(io.ResultFileError, match="corrupted"):
        io.load(path)
    assert cli.main(["plot", str(path)]) == 1
    assert "Fletcher-32" in capsys.readouterr().err
    with pytest.raises(io.ResultFileError, match="corrupted"):
        io.Writer.reopen(path).restart()


def test_a_case_file_that_is_not_utf8_is_named(tmp_path):
    path = tmp_path / "latin.toml"
    path.write_bytes(b'method = "sun"\n# caf\xe9\n[scene]\nname = "hydrostatic"\n')
    with pytest.raises(casefile.CaseError, match="not UTF-8 text"):
        casefile.load_case(path)


@pytest.mark.parametrize("name", ["a/b", "p$1", ""])
def test_probe_names_that_the_file_or_the_plots_cannot_carry_are_refused(name):
    with pytest.raises(ValueError, match="probe"):
        scenes.hydrostatic(l0=0.05, probes=[PressureProbe(name, 0.2, 0.02)], settle=0)


@pytest.mark.parametrize(
    "target, fit, words",
    [
        ({}, {"gamma": (0.0, 1.0)}, "no record to fit to"),
        ({"p": ([], [])}, {"gamma": (0.0, 1.0)}, "is empty"),
        ({"p": ([0.0, 0.01], [1.0, math.nan])}, {"gamma": (0.0, 1.0)}, "NaN or infinite"),
        ({"p": ([0.0, 0.01], [1.0])}, {"gamma": (0.0, 1.0)}, "one length"),
        ({"p": ([0.0, 0.01], [1.0, 2.0])}, {"nosuch": (0.0, 1.0)}, "unknown parameter"),
        ({"p": ([0.0, 0.01], [1.0, 2.0])}, {"gamma": (0.0, math.inf)}, "must be finite"),
    ],
)
def test_calibrate_refuses_bad_records_and_keys_before_simulating(target, fit, words):
    gauge = scenes.hydrostatic(l0=0.05, probes=[PressureProbe("p", 0.2, 0.02)], settle=0)
    with pytest.raises(ValueError, match=words):
        jaxmps.calibrate(gauge, target, fit, steps=1)


def test_a_one_column_record_is_skipped_with_a_warning_and_the_summary_written(tmp_path, capsys):
    (tmp_path / "rec.csv").write_text("t\n0\n0.01\n")
    (tmp_path / "case.toml").write_text(
        'method = "sun"\nl0 = 0.05\nt_end = 0.01\n[scene]\nname = "hydrostatic"\n'
        '[[probes]]\ntype = "pressure"\nname = "p"\nx = 0.2\ny = 0.02\n'
        '[[experiment]]\nfile = "rec.csv"\nprobe = "p"\n'
    )
    out = tmp_path / "run"
    assert cli.main(["run", str(tmp_path / "case.toml"), "--out", str(out), "--quiet"]) == 0
    assert "needs two columns" in capsys.readouterr().err
    assert (out / "summary.json").exists() and (out / "probes.png").exists()


def test_records_are_never_echoed_and_devices_or_huge_files_not_read(tmp_path, monkeypatch):
    (tmp_path / "secret.txt").write_text("0,1\nroot:x:0:0:hunter2\n")
    (tmp_path / "big.csv").write_text("0,1\n" * 1000)
    (tmp_path / "ok.csv").write_text("t,p\n0,1\n0.5,2\n")
    entries = "".join(
        f'[[experiment]]\nfile = "{name}"\nprobe = "p{k}"\n'
        for k, name in enumerate(["secret.txt", "/dev/zero", "big.csv", "ok.csv"])
    )
    (tmp_path / "case.toml").write_text(f'[scene]\nname = "hydrostatic"\n{entries}')
    case = casefile.load_case(tmp_path / "case.toml", allowed=["/dev/zero"])
    monkeypatch.setattr(casefile, "RECORD_LIMIT", 2000)
    refs, problems = casefile.experiment_references(case)
    assert list(refs) == ["p3"]
    np.testing.assert_array_equal(refs["p3"][1], [1.0, 2.0])
    text = "\n".join(problems)
    assert "line 2 is not columns of numbers" in text and "hunter2" not in text
    assert "not a regular file" in text
    assert "more than a record's" in text


def test_records_outside_the_case_folder_are_refused_unless_allowed(tmp_path, capsys):
    (tmp_path / "outside.csv").write_text("0,1\n1,2\n")
    folder = tmp_path / "case"
    (folder / "data").mkdir(parents=True)
    (folder / "data" / "inside.csv").write_text("0,1\n1,2\n")
    (folder / "data" / "link.csv").symlink_to(tmp_path / "outside.csv")
    for name in ("../outside.csv", str(tmp_path / "outside.csv"), "data/link.csv"):
        (folder / "case.toml").write_text(
            f'[scene]\nname = "hydrostatic"\n[[experiment]]\nfile = "{name}"\nprobe = "p"\n'
        )
        with pytest.raises(casefile.CaseError, match="outside the case file's folder"):
            casefile.load_case(folder / "case.toml")
        case = casefile.load_case(folder / "case.toml", allowed=[tmp_path / "outside.csv"])
        assert casefile.experiment_references(case)[0]["p"][1].tolist() == [1.0, 2.0]
    (folder / "case.toml").write_text(
        '[scene]\nname = "hydrostatic"\n[[experiment]]\nfile = "data/inside.csv"\nprobe = "p"\n'
    )
    assert casefile.experiment_references(casefile.load_case(folder / "case.toml"))[0]
    (folder / "case.toml").write_text(
        '[scene]\nname = "hydrostatic"\n[[experiment]]\nfile = "../outside.csv"\nprobe = "p"\n'
    )
    out = tmp_path / "never"
    with pytest.raises(SystemExit, match="--allow-record"):
        cli.main(["run", str(folder / "case.toml"), "--out", str(out)])
    assert not out.exists()


def test_the_projects_case_files_read_their_records_from_their_own_folder():
    import glob
    import os

    cases = glob.glob(
        os.path.join(
            os.path.dirname(__file__), "..", "experiments", "validation", "cases", "*.toml"
        )
    )
    assert len(cases) >= 8
    for path in cases:
        case = casefile.load_case(path)
        refs, problems = casefile.experiment_references(case)
        assert not problems and len(refs) == len(case.experiment), path


def test_save_interval_of_a_fixed_step_gives_the_frames_of_the_same_steps(tank):
    dt = float(tank.params.dt)
    by_steps = jaxmps.simulate(tank, 0.05, save_every=4, progress=False)
    by_time = jaxmps.simulate(tank, 0.05, save_interval=4 * dt, adaptive=False, progress=False)
    np.testing.assert_array_equal(by_time.steps, by_steps.steps)
    np.testing.assert_array_equal(by_time.pressures, by_steps.pressures)


@pytest.mark.parametrize(
    "kwargs, error, words",
    [
        (dict(save_interval=0.01, adaptive=False), ValueError, "not a whole number; use"),
        (dict(save_interval=1e-6, dt=1e-3), ValueError, "not a whole number"),
        (dict(save_interval=-1.0), ValueError, "finite number of seconds > 0"),
        (dict(save_interval=float("nan")), ValueError, "finite number of seconds > 0"),
        (dict(save_interval=0.01, save_every=3), TypeError, "not both"),
        (dict(adaptive=True, save_every=3), TypeError, "fixes the step"),
        (dict(adaptive=True, dt=1e-3), TypeError, "fixes the step"),
    ],
)
def test_ambiguous_output_intervals_are_refused(tank, kwargs, error, words):
    with pytest.raises(error, match=words):
        jaxmps.simulate(tank, 0.05, progress=False, **kwargs)


def test_the_compile_cache_is_created_private_and_a_shared_one_refused(tmp_path, capsys):
    new = tmp_path / "fresh" / "xla"
    code = f"from jaxmps import compile_cache; compile_cache.enable({str(new)!r})"
    subprocess.run([sys.executable, "-c", code], check=True)
    assert new.stat().st_mode & 0o777 == 0o700
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)
    args = ["run", "hydrostatic", "--l0", "0.05", "--t-end", "0.01", "--quiet"]
    assert cli.main([*args, "--out", str(tmp_path / "r"), "--cache-dir", str(shared)]) == 1
    err = capsys.readouterr().err
    assert "may be written by others (mode 777)" in err and f"chmod 700 {shared}" in err
    assert not (tmp_path / "r").exists()  # refused before anything was written
