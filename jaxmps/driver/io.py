"""HDF5 output, written frame by frame and flushed, and read back by `load`.

Layout:
    /particles/kind            (N,) int8     FLUID=0, WALL=1, DUMMY=2
    /frames/time               (F,)          s
    /frames/step               (F,) int64    step index of each frame
    /frames/position           (F, N, 2)     m
    /frames/velocity           (F, N, 2)     m/s
    /frames/pressure           (F, N)        Pa
    /diagnostics/<name>        (S,)          one entry per step (time, u_max, courant,
                                             cg_iterations, cg_residual, n_surface, density_max,
                                             max_neighbors, max_row, ppe_neighbors,
                                             near_neighbors, rebuilt, preconditioner_built,
                                             max_displacement, flags)
    /probes/<name>/time, value (S,)          every step: s, and Pa (pressure) or m (level)
    /restart/slot0, slot1/<i>                the carry after a frame (step.Carry: neighbour
                                             table, last PPE solutions, preconditioner), its
                                             leaves in tree order; two slots written in turn,
                                             attribute `frame` (the frame it belongs to), so
                                             that an interrupted write leaves the other one
    root attributes: scene, config (JSON), params (JSON), meta (JSON), jaxmps_version,
                     status ("running", "complete", "interrupted" or the error message),
                     frames (frames completely written), row_capacity, max_neighbors,
                     ppe_neighbors and near_neighbors when set (the capacities in use at the
                     last frame), and
                     for a restart: case (TOML of the case that built the scene, when
                     known), t_end, save_every (steps, fixed dt) or save_interval (s, adaptive)

Next to each file the Writer puts an XDMF sidecar (`result.xmf`, see `write_xdmf`) so that
ParaView opens the particles with pressure, velocity and kind as point data.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from importlib.metadata import version

import h5py
import numpy as np

from jaxmps.core.config import CAPACITIES

FRAME_FIELDS = ("position", "velocity", "pressure")


@dataclass
class Result:
    """Frames of a run: times (F,), positions (F, N, 2), velocities (F, N, 2), pressures (F, N),
    kinds (N,), per-step diagnostics (dict of (S,) arrays), probe histories (name ->
    {"time", "value"}, every step), the configuration and metadata."""

    scene: str
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    pressures: np.ndarray
    kinds: np.ndarray
    diagnostics: dict
    config: dict
    params: dict
    meta: dict
    status: str = "complete"
    summary: dict = field(default_factory=dict)
    path: str | None = None
    probes: dict = field(default_factory=dict)  # name -> {"time": (S,), "value": (S,)}
    steps: np.ndarray | None = None  # (F,) step index of each frame
    case: str | None = None  # TOML of the case that built the scene, when known


class ResultFileError(ValueError):
    """A result file that cannot be read: empty, truncated, not HDF5, not a jaxmps result,
    or held open by another process (`held`)."""

    def __init__(self, message: str, held: bool = False) -> None:
        super().__init__(message)
        self.held = held


def open_result(path: str | os.PathLike, mode: str = "r") -> h5py.File:
    """The result file at `path`, opened by h5py in `mode` ("r" or "r+"), or an error that
    says what is wrong with it and what to do."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no result file at {path}")
    try:
        f = h5py.File(path, mode)
    except OSError as exc:
        if "unable to lock file" in str(exc).lower():
            raise ResultFileError(
                f"{path} is open in another process (a run still writing it?); wait for it to "
                "finish, or read a copy of the file",
                held=True,
            ) from None
        raise ResultFileError(
            f"{path} is not a readable HDF5 file (empty, truncated or another format)"
        ) from None
    if "frames" not in f or "time" not in f["frames"] or "scene" not in f.attrs:
        f.close()
        raise ResultFileError(f"{path} is HDF5 but not a jaxmps result (no /frames or scene)")
    return f


def _dataset(group: h5py.Group, name: str, **kwargs) -> h5py.Dataset:
    """A dataset with a Fletcher-32 checksum on every chunk (HDF5 verifies it on each read,
    so a corrupted file is an error, not wrong numbers); scalars, which HDF5 cannot chunk,
    go without."""
    shape = np.shape(kwargs["data"]) if "data" in kwargs else kwargs["shape"]
    return group.create_dataset(name, fletcher32=len(shape) > 0, **kwargs)


def _corrupted(path: str | os.PathLike, exc: OSError) -> ResultFileError:
    return ResultFileError(
        f"{os.fspath(path)} is corrupted: HDF5 could not read a dataset ({exc}); a failed "
        "Fletcher-32 checksum means the bytes on disk changed after they were written. "
        "Run the case again or restore the file from a copy"
    )


class ResultExistsError(FileExistsError):
    """A run would write over a result file that holds another run."""


def _claim_existing(path: str, overwrite: bool) -> None:
    """Refuse to write over `path` unless `overwrite`; and never while another process has
    it open (HDF5's lock: a run still writing it, a reader), which is checked before the file
    is truncated."""
    try:
        with open_result(path, "r+") as f:
            status = str(f.attrs.get("status", "unknown"))
            frames = int(f.attrs.get("frames", 0))
    except ResultFileError as exc:
        if exc.held:
            raise ResultExistsError(f"{exc}; or choose another output directory") from None
        status, frames = "unreadable", 0
    if not overwrite:
        hint = " or resume it (--resume / resume=True)" if status == "interrupted" else ""
        raise ResultExistsError(
            f"{path} already holds a run (status {status!r}, {frames} frames); choose another "
            f"output directory, pass --overwrite (overwrite=True) to replace it{hint}"
        )


class Writer:
    """Appends frames and per-step diagnostics to an HDF5 file, flushing after each write so
    an interrupted run keeps everything written so far."""

    def __init__(
        self,
        path: str | os.PathLike,
        scene,
        params,
        *,
        case: str | None = None,
        t_end: float | None = None,
        save_every: int | None = None,
        overwrite: bool = False,
        save_interval: float | None = None,
    ) -> None:
        self.path = os.fspath(path)
        os.makedirs(os.path.dirname(os.path.abspath(self.path)), exist_ok=True)
        if os.path.exists(self.path):
            _claim_existing(self.path, overwrite)
        self.file = h5py.File(self.path, "w" if overwrite else "w-")
        f = self.file
        f.attrs["scene"] = scene.name
        f.attrs["config"] = json.dumps(scene.config.to_dict())
        f.attrs["params"] = json.dumps(params.to_dict())
        f.attrs["meta"] = json.dumps(scene.meta)
        f.attrs["jaxmps_version"] = version("jaxmps")
        f.attrs["status"] = "running"
        f.attrs["frames"] = 0
        if case is not None:
            f.attrs["case"] = case
        if t_end is not None:
            f.attrs["t_end"] = float(t_end)
        if save_every is not None:
            f.attrs["save_every"] = int(save_every)
        if save_interval is not None:
            f.attrs["save_interval"] = float(save_interval)
        _dataset(f, "particles/kind", data=scene.kinds)
        n = scene.config.n_total
        dtype = scene.config.dtype
        _dataset(f, "frames/time", shape=(0,), maxshape=(None,), dtype=dtype)
        _dataset(f, "frames/step", shape=(0,), maxshape=(None,), dtype=np.int64)
        for name, tail in (("position", (n, 2)), ("velocity", (n, 2)), ("pressure", (n,))):
            _dataset(
                f,
                f"frames/{name}",
                shape=(0, *tail),
                maxshape=(None, *tail),
                dtype=dtype,
                chunks=(1, *tail),
            )
        f.create_group("diagnostics")
        f.flush()

    @classmethod
    def reopen(cls, path: str | os.PathLike) -> Writer:
        """Open an existing result file to append to it (a restart)."""
        self = cls.__new__(cls)
        self.path = os.fspath(path)
        self.file = open_result(self.path, "r+")
        return self

    def frame(
        self,
        time: float,
        position,
        velocity,
        pressure,
        *,
        step: int | None = None,
        capacity: dict[str, int] | None = None,
    ) -> None:
        """Append one frame; the `frames` attribute counts it only once all of it is written.
        capacity: Config.capacities() in use, kept so a restart continues with them."""
        f = self.file
        k = int(f.attrs.get("frames", f["frames/time"].shape[0]))
        values = dict(time=time, position=position, velocity=velocity, pressure=pressure)
        if "frames/step" in f:
            values["step"] = -1 if step is None else step
        for name, value in values.items():
            ds = f[f"frames/{name}"]
            ds.resize(k + 1, axis=0)
            ds[k] = np.asarray(value)
        for name, value in (capacity or {}).items():
            f.attrs[name] = int(value)
        f.attrs["frames"] = k + 1
        f.flush()

    def carry(self, frame: int, leaves: list) -> None:
        """Store the carry that continues the run from frame number `frame` (0-based), in slot
        frame % 2; call it before `frame()` counts that frame."""
        f = self.file
        slot = f.require_group(f"restart/slot{frame % 2}")
        slot.attrs["frame"] = -1  # invalid until every leaf is written
        for i, leaf in enumerate(leaves):
            value = np.asarray(leaf)
            name = str(i)
            kept = slot.get(name)
            stale = kept is not None and (kept.shape, kept.dtype) != (value.shape, value.dtype)
            if stale:  # the capacities grew since the slot was written
                del slot[name]
            if name in slot:
                slot[name][...] = value
            else:
                _dataset(slot, name, data=value)
        for name in [k for k in slot if int(k) >= len(leaves)]:
            del slot[name]
        slot.attrs["frame"] = frame
        f.flush()

    def restart(self) -> dict:
        """`_restart`, with a dataset that fails its checksum reported as a ResultFileError."""
        try:
            return self._restart()
        except OSError as exc:
            raise _corrupted(self.path, exc) from None

    def _restart(self) -> dict:
        """Truncate the file to its last complete frame and return what a restart needs:
        frames (time, step, position, velocity, pressure arrays), diagnostics and probe values
        up to that frame's step, the carry stored with it (leaves, None if the file has none),
        the capacities, and the run attributes. Diagnostics and probes written after the last
        frame (an interrupted chunk) are dropped."""
        f = self.file
        if "frames/step" not in f or not {"save_every", "save_interval"} & set(f.attrs):
            raise ValueError(
                f"{self.path} was written without restart information (an older jaxmps); "
                "run it again from the start"
            )
        n = int(f.attrs.get("frames", min(f[f"frames/{k}"].shape[0] for k in f["frames"])))
        if n < 1:
            raise ValueError(f"{self.path} holds no complete frame; run it again from the start")
        for ds in f["frames"].values():
            ds.resize(n, axis=0)
        frames = {k: ds[...] for k, ds in f["frames"].items()}
        steps = int(frames["step"][-1])
        for ds in f["diagnostics"].values():
            ds.resize(min(steps, ds.shape[0]), axis=0)
        for g in f.get("probes", {}).values():
            for ds in g.values():
                ds.resize(min(steps, ds.shape[0]), axis=0)
        f.attrs["status"] = "running"
        f.flush()
        slots = [g for g in f.get("restart", {}).values() if int(g.attrs["frame"]) == n - 1]
        carry = [slots[0][str(i)][()] for i in range(len(slots[0]))] if slots else None
        return dict(
            frames=frames,
            carry=carry,
            diagnostics={k: ds[...] for k, ds in f["diagnostics"].items()},
            probes={name: g["value"][...] for name, g in f.get("probes", {}).items()},
            capacity={k: int(f.attrs[k]) for k in CAPACITIES if k in f.attrs},
            config=str(f.attrs["config"]),
            params=str(f.attrs["params"]),
            **_output_attrs(f.attrs),
            t_end=float(f.attrs["t_end"]),
            case=str(f.attrs["case"]) if "case" in f.attrs else None,
        )

    def diagnostics(self, diag: dict[str, np.ndarray]) -> None:
        g = self.file["diagnostics"]
        for name, values in diag.items():
            values = np.asarray(values)
            if name not in g:
                _dataset(g, name, shape=(0,), maxshape=(None,), dtype=values.dtype)
            ds = g[name]
            k = ds.shape[0]
            ds.resize(k + len(values), axis=0)
            ds[k:] = values
        self.file.flush()

    def probes(self, names: list[str], time: np.ndarray, values: np.ndarray) -> None:
        """Append per-step probe values (S, P) under /probes/<name>/{time,value}."""
        for k, name in enumerate(names):
            for key, data in (("time", time), ("value", values[:, k])):
                path = f"probes/{name}/{key}"
                if path not in self.file:
                    _dataset(self.file, path, shape=(0,), maxshape=(None,), dtype=data.dtype)
                ds = self.file[path]
                n = ds.shape[0]
                ds.resize(n + len(data), axis=0)
                ds[n:] = data
        self.file.flush()

    def close(self, status: str = "complete", summary: dict | None = None) -> None:
        if self.file:
            self.file.attrs["status"] = status
            if summary is not None:
                self.file.attrs["summary"] = json.dumps(summary)
            self.file.close()
            self.file = None
            write_xdmf(self.path)


class EnsembleWriter:
    """Appends the frames, diagnostics and probes of an ensemble (`driver.ensemble`) to
    `ensemble.h5`, flushed after each write. Layout (M members, F frames, S steps):

        /particles/kind            (N,) int8
        /frames/time, step         (F,)            shared by the members
        /frames/position           (M, F, N, 2)    m; NaN after a member failed
        /frames/velocity           (M, F, N, 2)    m/s
        /frames/pressure           (M, F, N)       Pa
        /diagnostics/<name>        (M, S)          as in result.h5, one row per member
        /probes/<name>/time        (S,)            s
        /probes/<name>/value       (M, S)          Pa or m
        root attributes: kind = "ensemble", scene, config, meta (JSON), params (JSON list, one
                         per member), values (JSON {path: [value per member]}), members,
                         status (JSON list, per member), frames, save_every, t_end, summary
    """

    def __init__(
        self,
        path: str | os.PathLike,
        scene,
        params: list[dict],
        values: dict,
        *,
        save_every: int,
        t_end: float,
        overwrite: bool = False,
    ) -> None:
        self.path = os.fspath(path)
        os.makedirs(os.path.dirname(os.path.abspath(self.path)), exist_ok=True)
        if os.path.exists(self.path):
            _claim_existing(self.path, overwrite)
        self.file = f = h5py.File(self.path, "w" if overwrite else "w-")
        m, n, dtype = len(params), scene.config.n_total, scene.config.dtype
        f.attrs.update(
            kind="ensemble",
            scene=scene.name,
            config=json.dumps(scene.config.to_dict()),
            meta=json.dumps(scene.meta),
            params=json.dumps(params),
            values=json.dumps({k: np.asarray(v).tolist() for k, v in values.items()}),
            members=m,
            status=json.dumps(["running"] * m),
            frames=0,
            save_every=int(save_every),
            t_end=float(t_end),
            jaxmps_version=version("jaxmps"),
        )
        _dataset(f, "particles/kind", data=scene.kinds)
        _dataset(f, "frames/time", shape=(0,), maxshape=(None,), dtype=dtype)
        _dataset(f, "frames/step", shape=(0,), maxshape=(None,), dtype=np.int64)
        for name, tail in (("position", (n, 2)), ("velocity", (n, 2)), ("pressure", (n,))):
            _dataset(
                f,
                f"frames/{name}",
                shape=(m, 0, *tail),
                maxshape=(m, None, *tail),
                dtype=dtype,
                chunks=(1, 1, *tail),
            )
        f.create_group("diagnostics")
        f.flush()

    def frame(self, time: float, step: int, **fields) -> None:
        """Append one frame of every member (fields (M, ...) by name)."""
        f = self.file
        k = int(f.attrs["frames"])
        for name, value in (("time", time), ("step", step)):
            f[f"frames/{name}"].resize(k + 1, axis=0)
            f[f"frames/{name}"][k] = value
        for name, value in fields.items():
            ds = f[f"frames/{name}"]
            ds.resize(k + 1, axis=1)
            ds[:, k] = value
        f.attrs["frames"] = k + 1
        f.flush()

    def _append(self, path: str, values: np.ndarray) -> None:
        if path not in self.file:
            shape = (*values.shape[:-1], 0)
            maxshape = (*values.shape[:-1], None)
            _dataset(self.file, path, shape=shape, maxshape=maxshape, dtype=values.dtype)
        ds = self.file[path]
        k = ds.shape[-1]
        ds.resize(k + values.shape[-1], axis=values.ndim - 1)
        ds[..., k:] = values

    def diagnostics(self, diag: dict[str, np.ndarray]) -> None:
        """Append (M, S) diagnostics."""
        for name, values in diag.items():
            self._append(f"diagnostics/{name}", np.asarray(values))
        self.file.flush()

    def probes(self, names: list[str], time: np.ndarray, values: np.ndarray) -> None:
        """Append probe values (M, S, P) and their times (S,)."""
        for k, name in enumerate(names):
            self._append(f"probes/{name}/time", np.asarray(time))
            self._append(f"probes/{name}/value", np.asarray(values[:, :, k]))
        self.file.flush()

    def close(self, status: str, statuses: list[str], summary: dict) -> None:
        if self.file:
            self.file.attrs["status"] = json.dumps(statuses)
            self.file.attrs["run_status"] = status
            self.file.attrs["summary"] = json.dumps(summary)
            self.file.close()
            self.file = None


def load_ensemble(path: str | os.PathLike) -> dict:
    """An `ensemble.h5` as a dict: the EnsembleResult fields (times, steps, positions,
    velocities, pressures, kinds, diagnostics, probes, status, values, params, summary)."""
    path = os.fspath(path)
    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("kind") != "ensemble":
                raise ResultFileError(f"{path} is not a jaxmps ensemble file (no kind = ensemble)")
            fr = f["frames"]
            return dict(
                scene=str(f.attrs["scene"]),
                times=fr["time"][...],
                steps=fr["step"][...],
                positions=fr["position"][...],
                velocities=fr["velocity"][...],
                pressures=fr["pressure"][...],
                kinds=f["particles/kind"][...],
                diagnostics={k: ds[...] for k, ds in f["diagnostics"].items()},
                probes={
                    k: {"time": g["time"][...], "value": g["value"][...]}
                    for k, g in f.get("probes", {}).items()
                },
                status=json.loads(f.attrs["status"]),
                values={k: np.asarray(v) for k, v in json.loads(f.attrs["values"]).items()},
                params=json.loads(f.attrs["params"]),
                summary=json.loads(f.attrs.get("summary", "{}")),
                path=path,
            )
    except OSError as exc:
        raise _corrupted(path, exc) from None


def _output_attrs(attrs) -> dict:
    """save_every (steps between frames of a fixed-step run) and save_interval (seconds
    between frames of an adaptive one), each None where the file has none."""
    every, interval = attrs.get("save_every"), attrs.get("save_interval")
    return dict(
        save_every=None if every is None else int(every),
        save_interval=None if interval is None else float(interval),
    )


def read_run_info(path: str | os.PathLike) -> dict:
    """The restart attributes of a result file: case (TOML or None), t_end, save_every or
    save_interval, status, scene, frames (complete frames) and last_time (of the last
    complete frame)."""
    with open_result(path) as f:
        a = f.attrs
        n = int(a.get("frames", f["frames/time"].shape[0]))
        return dict(
            last_time=float(f["frames/time"][n - 1]) if n else float("nan"),
            case=str(a["case"]) if "case" in a else None,
            t_end=float(a["t_end"]) if "t_end" in a else None,
            **_output_attrs(a),
            status=str(a["status"]),
            scene=str(a["scene"]),
            frames=n,
        )


_XDMF_TYPES = {"f": "Float", "i": "Int", "u": "UInt"}


def _xdmf_item(h5name: str, ds, frame: int | None) -> str:
    """A DataItem for dataset `ds`: the whole of it, or the hyperslab of one frame."""
    kind = _XDMF_TYPES[ds.dtype.kind]
    if kind == "Int" and ds.dtype.itemsize == 1:
        kind = "Char"
    shape = ds.shape
    data = (
        f'<DataItem Dimensions="{" ".join(map(str, shape))}" NumberType="{kind}" '
        f'Precision="{ds.dtype.itemsize}" Format="HDF">{h5name}:{ds.name}</DataItem>'
    )
    if frame is None:
        return data
    tail = shape[1:]
    rank = len(shape)
    start = " ".join(map(str, (frame,) + (0,) * (rank - 1)))
    stride = " ".join(["1"] * rank)
    count = " ".join(map(str, (1, *tail)))
    return (
        f'<DataItem ItemType="HyperSlab" Dimensions="{" ".join(map(str, tail))}" '
        f'Type="HyperSlab"><DataItem Dimensions="3 {rank}" Format="XML">{start} {stride} '
        f"{count}</DataItem>{data}</DataItem>"
    )


def write_xdmf(path: str | os.PathLike, xmf_path: str | os.PathLike | None = None) -> str:
    """Write the XDMF 3 sidecar of a result file (default: same name, .xmf) and return its
    path: a temporal collection with one Polyvertex grid per frame, geometry XY from
    /frames/position and point data pressure (scalar), velocity (2-component vector) and
    kind (0 fluid, 1 wall, 2 dummy), each a hyperslab of the HDF5 datasets."""
    path = os.fspath(path)
    xmf_path = os.fspath(xmf_path) if xmf_path else os.path.splitext(path)[0] + ".xmf"
    h5name = os.path.relpath(path, os.path.dirname(os.path.abspath(xmf_path)))
    with open_result(path) as f:
        n_frames = int(f.attrs.get("frames", f["frames/time"].shape[0]))
        times = f["frames/time"][:n_frames]
        pos, vel, pres = (f[f"frames/{k}"] for k in ("position", "velocity", "pressure"))
        kind = f["particles/kind"]
        n = kind.shape[0]
        grids = []
        for k in range(min(n_frames, pos.shape[0], vel.shape[0], pres.shape[0])):
            grids.append(
                f'<Grid Name="frame{k}" GridType="Uniform"><Time Value="{float(times[k])!r}"/>'
                f'<Topology TopologyType="Polyvertex" NumberOfElements="{n}" '
                f'NodesPerElement="1"/>'
                f'<Geometry GeometryType="XY">{_xdmf_item(h5name, pos, k)}</Geometry>'
                f'<Attribute Name="pressure" AttributeType="Scalar" Center="Node">'
                f"{_xdmf_item(h5name, pres, k)}</Attribute>"
                f'<Attribute Name="velocity" AttributeType="Vector" Center="Node">'
                f"{_xdmf_item(h5name, vel, k)}</Attribute>"
                f'<Attribute Name="kind" AttributeType="Scalar" Center="Node">'
                f"{_xdmf_item(h5name, kind, None)}</Attribute></Grid>"
            )
    text = (
        '<?xml version="1.0" ?>\n<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>\n'
        '<Xdmf Version="3.0" xmlns:xi="http://www.w3.org/2001/XInclude"><Domain>\n'
        '<Grid Name="particles" GridType="Collection" CollectionType="Temporal">\n'
        + "\n".join(grids)
        + "\n</Grid></Domain></Xdmf>\n"
    )
    with open(xmf_path, "w", encoding="utf-8") as out:
        out.write(text)
    return xmf_path


def load(path: str | os.PathLike):
    """Read a result file back into a `Result` (`ResultFileError` for a file that is not
    one, or not a whole one)."""
    try:
        return _load(path)
    except KeyError as exc:
        raise ResultFileError(f"{os.fspath(path)} is an incomplete jaxmps result ({exc})") from None
    except FileNotFoundError:
        raise
    except OSError as exc:
        raise _corrupted(path, exc) from None


def _load(path: str | os.PathLike):
    with open_result(path) as f:
        n = int(f.attrs.get("frames", f["frames/time"].shape[0]))
        frames = {k: f[f"frames/{k}"][:n] for k in ("time", *FRAME_FIELDS)}
        diagnostics = {k: v[...] for k, v in f["diagnostics"].items()}
        probes = {
            name: {"time": g["time"][...], "value": g["value"][...]}
            for name, g in f.get("probes", {}).items()
        }
        return Result(
            scene=str(f.attrs["scene"]),
            times=frames["time"],
            positions=frames["position"],
            velocities=frames["velocity"],
            pressures=frames["pressure"],
            kinds=f["particles/kind"][...],
            diagnostics=diagnostics,
            config=json.loads(f.attrs["config"]),
            params=json.loads(f.attrs["params"]),
            meta=json.loads(f.attrs["meta"]),
            status=str(f.attrs["status"]),
            summary=json.loads(f.attrs["summary"]) if "summary" in f.attrs else {},
            path=os.fspath(path),
            probes=probes,
            steps=f["frames/step"][:n] if "frames/step" in f else None,
            case=str(f.attrs["case"]) if "case" in f.attrs else None,
        )
