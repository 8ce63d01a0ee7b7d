"""HDF5 trajectories: write a run frame by frame, read it back, resume it.

A trajectory file holds the static :class:`~prism.model.Model` once and the dynamic
:class:`~prism.state.State` at every saved frame, plus the energy terms the caller tracks. SI units
throughout. The layout below is format ``"prism-trajectory"``, ``format_version`` 1.

File attributes (``/``)
-----------------------
==================  ========  ===========================================================================
``format``          str       ``"prism-trajectory"``
``format_version``  int64     ``1``
``units``           str       JSON ``{"length": "m", "mass": "kg", "time": "s", "force": "N",
                              "energy": "J", "angle": "rad", "pressure": "Pa"}``
``dt``              float64   time step [s]
``frame_every``     int64     time steps between two saved frames
``scene``           str       scene name given by the caller (may be empty)
``parameters``      str       JSON object of the caller's run parameters
``prism_version``   str       ``prism.__version__`` of the writer that created the file
``created``         str       ISO 8601 UTC time of creation, e.g. ``2025-01-31T12:00:00+00:00``
``n_frames``        int64     number of *complete* frames; written last for each frame
==================  ========  ===========================================================================

Group ``/model`` (written once, never rewritten)
------------------------------------------------
* One dataset per ndarray field of :class:`~prism.model.Model` (``Model.arrays()``: ``node_mass``,
  ``node_inertia``, … ``load_frame_node``, ``gravity``), with the field's dtype (float64, int64 or
  uint8) and exact shape, including empty ones such as ``load_force`` of shape ``(0, 3)``.
* Attributes: ``gravity`` (float64 (3,), m/s², same values as the dataset), ``local_damping``
  (float64), ``materials`` (JSON list, one object per :class:`~prism.model.Material` with keys
  ``name``, ``young`` [Pa], ``poisson``, ``density`` [kg/m³], ``friction_angle`` [rad],
  ``shear_ratio``, ``restitution``, in ``node_material`` index order) and ``node_names`` (JSON object label → node index).

Group ``/frames`` (first axis = frame, extendable along it)
-----------------------------------------------------------
=================  =========  =======  ==============================================
``time``           (F,)       float64  simulated time [s]
``step``           (F,)       int64    time step index
``pos``            (F, n, 3)  float64  node positions [m]
``vel``            (F, n, 3)  float64  node velocities [m/s]
``quat``           (F, n, 4)  float64  node orientations (w, x, y, z), body → space
``angmom``         (F, n, 3)  float64  space-frame angular momenta [kg m²/s]
``bond_broken``    (F, nb)    uint8    1 once a bond has failed
``work_external``  (F,)       float64  running work of external loads [J]
``dissipated``     (F,)       float64  running energy removed by damping, friction, plasticity [J]
``plastic_work``   (F,)       float64  running plastic work of bonds (part of ``dissipated``) [J]
=================  =========  =======  ==============================================

and, per bond (bond plasticity, see :mod:`prism.bonds`), ``(F, nb)`` float64:
``bond_plastic_elongation`` (plastic elongation u_p [m]), ``bond_plastic_path`` (accumulated plastic
elongation κ [m]) and ``bond_axial_force`` (axial force N at the frame [N], > 0 in tension; the
plastic work of the next step needs it, so a resumed run is bit-identical); ``bond_break_log``
``(F, nb, 2)`` float64: per bond the time of its failure [s] and its mode (1 tension, 2 shear,
3 bending strength, 4 rupture strain), NaN for a bond that has not failed.

``plastic_work``, the three bond plasticity datasets and ``bond_break_log`` were added within
format version 1: readers treat them as optional; a file without the plasticity ones loads as
elastic bonds with zero plastic state, one without the log as failures not logged (NaN; rows of
frames written before an appending writer added it read NaN too). ``load_model`` likewise
defaults the model's ``bond_yield_force`` to inf, ``bond_hardening`` to 0 and
``bond_rupture_strain`` to inf when they are absent.

``n`` is the number of nodes, ``nb`` the number of bonds, ``F`` the number of rows. The ``(F, n, ·)``
and ``(F, nb, ·)`` datasets are chunked one frame per chunk (``(1, n, 3)``, ``(1, n, 4)``, ``(1, nb)``)
and take the optional gzip compression. The 1-D series are chunked 256 frames per chunk and never
compressed. A dataset may hold one row more than ``n_frames`` (a frame cut by a crash): readers use
the first ``n_frames`` rows only.

Group ``/energy`` (optional content)
------------------------------------
1-D float64 extendable datasets: ``time`` [s] and one per key of the ``energy`` dict passed with
the frames [J] (keys fixed by the first frame, e.g. ``kinetic_translational``, ``kinetic_rotational``,
``bond_elastic``, ``gravity_potential``, ``work_external``, ``dissipated``, ``balance``). Attribute
``keys``: JSON list of the keys in the caller's order. Empty when frames carry no energy.

The XDMF companion for ParaView (``run.xdmf`` and ``run.xdmf.h5``, see :mod:`prism.io.xdmf`) lives
in separate files; the trajectory holds only the groups above.

Crash safety
------------
Each :meth:`TrajectoryWriter.write_frame` writes the frame's rows and flushes the file, then sets
``n_frames`` and flushes again (HDF5 orders nothing within one flush, so the frame is declared
complete only once its data is on disk). A process killed at any point leaves a file that reads as
its last complete frame; ``TrajectoryWriter(path, model, ..., mode="a")`` resumes it and overwrites
any half-written frame. Written data is never moved: one-frame chunks are written once, the
uncompressed 1-D chunks are rewritten in place, and the file is created with HDF5's file space
strategy ``"none"`` (freed space is never reused; readers need HDF5 ≥ 1.10). HDF5 has no journal:
a kill during the first flush of a frame that splits a chunk-index B-tree node (about one frame in
32) could still damage earlier frames in principle; none of 300 writers killed at random points in
testing left a damaged file.

While a writer runs, HDF5's file locking keeps other processes out; set the environment variable
``HDF5_USE_FILE_LOCKING=FALSE`` in the reading process to look at a trajectory being written.
"""
from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from datetime import datetime, timezone
from pathlib import Path

import h5py
import numpy as np

from .. import __version__
from ..model import Material, Model
from ..state import State

__all__ = ["FORMAT", "FORMAT_VERSION", "UNITS", "Trajectory", "TrajectoryFormatError", "TrajectoryWriter",
           "open_trajectory", "read_trajectory", "load_model", "load_state"]

FORMAT = "prism-trajectory"
FORMAT_VERSION = 1
SUPPORTED_VERSIONS = (1,)
UNITS = {"length": "m", "mass": "kg", "time": "s", "force": "N", "energy": "J", "angle": "rad",
         "pressure": "Pa"}
FRAME_DATASETS = ("time", "step", "pos", "vel", "quat", "angmom", "bond_broken", "work_external",
                  "dissipated", "plastic_work", "bond_plastic_elongation", "bond_plastic_path",
                  "bond_axial_force", "bond_break_log")
#: frame datasets added within format version 1 (bond plasticity, the break log): optional when
#: reading
OPTIONAL_FRAME_DATASETS = ("plastic_work", "bond_plastic_elongation", "bond_plastic_path",
                           "bond_axial_force", "bond_break_log")
#: fill value of a frame dataset's rows never written (those of frames written before an appending
#: writer added an optional dataset): the defaults of State (0, or NaN for "no failure logged")
_FILL = {"bond_break_log": np.nan}
#: Model arrays added within format version 1: optional when reading (Model's defaults)
OPTIONAL_MODEL_DATASETS = ("bond_yield_force", "bond_hardening", "bond_rupture_strain")
SERIES_CHUNK = 256          #: chunk length of the 1-D per-frame series
_MODEL_SETTINGS = ("local_damping", "materials", "node_names")   # Model fields stored as attributes


class TrajectoryFormatError(ValueError):
    """The file is not a PRISM trajectory, or one of an unsupported format version."""


# ----------------------------------------------------------------------------- helpers
def _frame_spec(n: int, nb: int) -> dict:
    """Per-frame datasets (FRAME_DATASETS): name → (shape of one frame, dtype)."""
    return {"time": ((), np.float64), "step": ((), np.int64), "pos": ((n, 3), np.float64),
            "vel": ((n, 3), np.float64), "quat": ((n, 4), np.float64), "angmom": ((n, 3), np.float64),
            "bond_broken": ((nb,), np.uint8), "work_external": ((), np.float64),
            "dissipated": ((), np.float64), "plastic_work": ((), np.float64),
            "bond_plastic_elongation": ((nb,), np.float64), "bond_plastic_path": ((nb,), np.float64),
            "bond_axial_force": ((nb,), np.float64), "bond_break_log": ((nb, 2), np.float64)}


def _create_series(group, name, row_shape, dtype, compression=None):
    """An empty dataset growing along axis 0: one frame per chunk, 1-D series in SERIES_CHUNK blocks;
    rows never written read as ``_FILL`` (default 0)."""
    if row_shape:
        chunks = (1, *(max(d, 1) for d in row_shape))
    else:           # uncompressed, so the chunk is rewritten in place as it fills (never moves)
        chunks, compression = (SERIES_CHUNK,), None
    # HDF5 rejects a chunk longer than a fixed dimension; a zero-length axis (no bonds) stays unlimited.
    maxshape = (None, *(d if d > 0 else None for d in row_shape))
    return group.create_dataset(name, shape=(0, *row_shape), maxshape=maxshape, chunks=chunks,
                                dtype=dtype, compression=compression, fillvalue=_FILL.get(name))


def _put(ds, k: int, value) -> None:
    """Write row k of ``ds``, sizing it to exactly k + 1 rows (drops a half-written row beyond)."""
    ds.resize(k + 1, axis=0)
    ds[k] = value


def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"run parameter of type {type(obj).__name__} is not JSON serialisable: {obj!r}")


def _py(value):
    """HDF5 attribute value → plain Python (str, int, float) where it is a scalar."""
    if isinstance(value, bytes):
        return value.decode("utf-8")
    if isinstance(value, np.generic):
        return value.item()
    return value


def open_trajectory(path, mode: str = "r", **h5py_kwargs) -> h5py.File:
    """Open ``path`` as an h5py file after checking it is a PRISM trajectory of a supported version.

    ``h5py_kwargs`` go to :class:`h5py.File` (e.g. ``rdcc_nbytes``).
    Raises FileNotFoundError if it does not exist and :class:`TrajectoryFormatError` if it is not
    HDF5, lacks the ``format`` attribute, has another ``format`` or an unsupported ``format_version``.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no trajectory file at {path}")
    if not h5py.is_hdf5(path):
        raise TrajectoryFormatError(f"{path}: not an HDF5 file (no HDF5 signature found); expected a "
                                    f"PRISM trajectory (HDF5 with format = {FORMAT!r})")
    try:
        f = h5py.File(path, mode, **h5py_kwargs)
    except BlockingIOError as e:
        raise BlockingIOError(e.errno, f"{path}: locked by another process (a TrajectoryWriter still "
                                       f"running?); set HDF5_USE_FILE_LOCKING=FALSE to read it anyway") from e
    try:
        _check_format(f, path)
    except BaseException:
        f.close()
        raise
    return f


def _check_format(f: h5py.File, path) -> int:
    if "format" not in f.attrs:
        raise TrajectoryFormatError(f"{path}: not a PRISM trajectory: the HDF5 file has no 'format' "
                                    f"attribute, expected format = {FORMAT!r}")
    fmt = _py(f.attrs["format"])
    if fmt != FORMAT:
        raise TrajectoryFormatError(f"{path}: not a PRISM trajectory: attribute 'format' is {fmt!r}, "
                                    f"expected {FORMAT!r}")
    supported = ", ".join(str(v) for v in SUPPORTED_VERSIONS)
    if "format_version" not in f.attrs:
        raise TrajectoryFormatError(f"{path}: PRISM trajectory without a 'format_version' attribute, "
                                    f"expected format_version {supported}")
    version = _py(f.attrs["format_version"])
    if isinstance(version, bool) or not isinstance(version, int) or version not in SUPPORTED_VERSIONS:
        raise TrajectoryFormatError(f"{path}: unsupported PRISM trajectory format_version {version!r}; "
                                    f"prism {__version__} reads format_version {supported}")
    return version


def _n_frames(f: h5py.File, path) -> int:
    if "n_frames" not in f.attrs:
        raise TrajectoryFormatError(f"{path}: PRISM trajectory without an 'n_frames' attribute")
    return int(f.attrs["n_frames"])


def _group(f: h5py.File, name: str, path) -> h5py.Group:
    if name not in f or not isinstance(f[name], h5py.Group):
        raise TrajectoryFormatError(f"{path}: incomplete PRISM trajectory: group '/{name}' is missing")
    return f[name]


def _rows(group: h5py.Group, name: str, n_frames: int, path, index=None) -> np.ndarray:
    """The first ``n_frames`` rows of dataset ``group[name]`` (or row ``index`` of them)."""
    ds = group.get(name)
    if not isinstance(ds, h5py.Dataset):
        raise TrajectoryFormatError(f"{path}: incomplete PRISM trajectory: dataset {group.name}/{name} "
                                    f"is missing")
    if ds.shape[0] < n_frames:
        raise TrajectoryFormatError(f"{path}: corrupt PRISM trajectory: {ds.name} has {ds.shape[0]} "
                                    f"rows but n_frames = {n_frames}")
    return ds[:n_frames] if index is None else ds[index]


def _energy_keys(group: h5py.Group) -> list | None:
    """Energy keys in the caller's order, or None while no frame has decided them."""
    return None if "keys" not in group.attrs else list(json.loads(_py(group.attrs["keys"])))


def _model_settings(g: h5py.Group, path) -> dict:
    """Decoded ``/model`` attributes: gravity, local_damping, materials (dicts), node_names."""
    try:
        return {"gravity": np.asarray(g.attrs["gravity"], dtype=np.float64),
                "local_damping": float(g.attrs["local_damping"]),
                "materials": json.loads(_py(g.attrs["materials"])),
                "node_names": {str(k): int(v) for k, v in json.loads(_py(g.attrs["node_names"])).items()}}
    except KeyError as e:
        raise TrajectoryFormatError(f"{path}: incomplete PRISM trajectory: /model attribute {e} "
                                    f"is missing") from None


def _write_model(g: h5py.Group, model: Model) -> None:
    for name, a in model.arrays().items():
        g.create_dataset(name, data=np.ascontiguousarray(a))
    g.attrs["gravity"] = np.asarray(model.gravity, dtype=np.float64)
    g.attrs["local_damping"] = float(model.local_damping)
    g.attrs["materials"] = json.dumps([dataclasses.asdict(m) for m in model.materials])
    g.attrs["node_names"] = json.dumps({str(k): int(v) for k, v in model.node_names.items()})


# ----------------------------------------------------------------------------- writer
class TrajectoryWriter:
    """Write a run to an HDF5 trajectory, one :meth:`write_frame` per saved frame.

    ``dt`` is the time step [s] and ``frame_every`` the number of steps between frames (metadata);
    ``scene`` and ``parameters`` (a JSON-serialisable dict) describe the run. ``compression`` is
    ``None`` or ``"gzip"`` for the per-node and per-bond ``/frames`` datasets. ``xdmf``: ``True``
    (or ``"views"``) keeps an XDMF file beside the HDF5 one (same stem, ``.xdmf``, plus its helper
    ``.xdmf.h5``) up to date after every frame; ``"hyperslab"`` selects the hyperslab-only XDMF
    layout (see :mod:`prism.io.xdmf`); ``False`` writes none.

    ``mode="w"`` creates (or truncates) the file. ``mode="a"`` reopens an existing trajectory of the
    same model (same numbers of nodes, bonds and pfacets, same ``dt`` and ``frame_every``) and appends
    after its last complete frame, leaving ``/model`` and the file attributes (except ``n_frames``)
    untouched; ``compression`` is then that of the existing datasets. If the file does not exist,
    ``"a"`` creates it like ``"w"``.

    >>> with TrajectoryWriter("run.h5", model, dt=1e-5, frame_every=100) as w:   # doctest: +SKIP
    ...     w.write_frame(state, energy={"kinetic": 0.0})
    """

    def __init__(self, path, model: Model, *, dt: float, frame_every: int = 1, scene: str = "",
                 parameters: Mapping | None = None, compression: str | None = None,
                 xdmf: bool | str = True, mode: str = "w"):
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        if isinstance(frame_every, bool) or int(frame_every) != frame_every or frame_every < 1:
            raise ValueError(f"frame_every must be a positive integer, got {frame_every!r}")
        if compression not in (None, "gzip"):
            raise ValueError(f"compression must be None or 'gzip', got {compression!r}")
        if mode not in ("w", "a"):
            raise ValueError(f"mode must be 'w' or 'a', got {mode!r}")
        if parameters is not None and not isinstance(parameters, Mapping):
            raise TypeError(f"parameters must be a dict, got {type(parameters).__name__}")
        layout = ("views" if xdmf else None) if isinstance(xdmf, bool) else xdmf
        if layout not in (None, "views", "hyperslab"):
            raise ValueError(f"xdmf must be True, False, 'views' or 'hyperslab', got {xdmf!r}")
        params_json = json.dumps(dict(parameters or {}), default=_json_default)

        self.path = Path(path)
        self.model = model
        self._row = _frame_spec(model.n_nodes, model.n_bonds)
        self._xdmf = None
        append = mode == "a" and self.path.exists()
        # No raw-data chunk cache: a frame's chunks are written by write_frame itself, leaving the
        # flushes only metadata. File space strategy "none": freed space is never reused.
        if append:
            self._file = open_trajectory(self.path, "r+", rdcc_nbytes=0)
        else:
            self._file = h5py.File(self.path, "w", fs_strategy="none", rdcc_nbytes=0)
        try:
            if append:
                self._check_append(model, float(dt), int(frame_every))
                frames = self._file["frames"]
                for name in OPTIONAL_FRAME_DATASETS:   # a file from before bond plasticity
                    if name not in frames:
                        row_shape, dtype = self._row[name]
                        _create_series(frames, name, row_shape, dtype, frames["pos"].compression)
            else:
                self._create(model, float(dt), int(frame_every), str(scene), params_json, compression)
            self._n_frames = _n_frames(self._file, self.path)
            energy = self._file["energy"]
            if self._n_frames == 0:    # energy of a frame that never completed does not count
                for name in list(energy):
                    del energy[name]
                energy.attrs.pop("keys", None)
            self._energy_keys = _energy_keys(energy)
            if layout is not None:
                from .xdmf import XdmfSeries
                self._xdmf = XdmfSeries(self._file, self.path, layout=layout)
                self._xdmf.prepare()
                self._xdmf.rewrite()
        except BaseException:
            if self._xdmf is not None:
                self._xdmf.close()
            self._file.close()
            self._file = None
            raise

    # ------------------------------------------------------------------ set-up
    def _create(self, model, dt, frame_every, scene, params_json, compression):
        f = self._file
        a = f.attrs
        a["format"] = FORMAT
        a["format_version"] = np.int64(FORMAT_VERSION)
        a["units"] = json.dumps(UNITS)
        a["dt"] = dt
        a["frame_every"] = np.int64(frame_every)
        a["scene"] = scene
        a["parameters"] = params_json
        a["prism_version"] = __version__
        a["created"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
        a["n_frames"] = np.int64(0)
        _write_model(f.create_group("model"), model)
        frames = f.create_group("frames")
        for name, (row_shape, dtype) in self._row.items():
            _create_series(frames, name, row_shape, dtype, compression)
        f.create_group("energy")
        f.flush()

    def _check_append(self, model, dt, frame_every):
        f, path = self._file, self.path
        g = _group(f, "model", path)
        _group(f, "frames", path)
        _group(f, "energy", path)
        found = tuple(g[name].shape[0] if name in g else -1
                      for name in ("node_mass", "bond_nodes", "facet_nodes"))
        given = (model.n_nodes, model.n_bonds, model.n_facets)
        if found != given:
            raise ValueError(f"{path}: cannot append: the file's model has {found[0]} nodes, {found[1]} "
                             f"bonds and {found[2]} pfacets, the given model {given[0]}, {given[1]} and "
                             f"{given[2]}")
        file_dt, file_every = float(f.attrs["dt"]), int(f.attrs["frame_every"])
        if (file_dt, file_every) != (dt, frame_every):
            raise ValueError(f"{path}: cannot append: the file has dt = {file_dt!r} s and frame_every = "
                             f"{file_every}, the writer was given dt = {dt!r} s and frame_every = "
                             f"{frame_every}")

    # ------------------------------------------------------------------ frames
    @property
    def n_frames(self) -> int:
        """Number of complete frames in the file."""
        return self._n_frames

    def write_frame(self, state: State, energy: Mapping | None = None) -> int:
        """Append ``state`` (and its energy terms [J]) as the next frame; return its index.

        The frame becomes visible to readers only once it is complete: the datasets are written
        first, ``n_frames`` last, then the file is flushed (and the XDMF file extended).
        """
        if self._file is None:
            raise ValueError(f"{self.path}: the trajectory writer is closed")
        values = {"time": float(state.time), "step": int(state.step), "pos": state.pos, "vel": state.vel,
                  "quat": state.quat, "angmom": state.angmom, "bond_broken": state.bond_broken,
                  "work_external": float(state.work_external), "dissipated": float(state.dissipated),
                  "plastic_work": float(state.plastic_work),
                  "bond_plastic_elongation": state.bond_plastic_elongation,
                  "bond_plastic_path": state.bond_plastic_path, "bond_axial_force": state.bond_axial_force,
                  "bond_break_log": state.bond_break_log}
        for name, (row_shape, _) in self._row.items():
            if np.shape(values[name]) != row_shape:
                raise ValueError(f"state.{name} has shape {np.shape(values[name])}, the model needs "
                                 f"{row_shape}")
        energy_values = self._check_energy(energy)

        k = self._n_frames
        frames = self._file["frames"]
        for name, v in values.items():
            _put(frames[name], k, v)
        if self._energy_keys is None:
            self._fix_energy_keys(list(energy_values))
        if energy_values:
            g = self._file["energy"]
            _put(g["time"], k, values["time"])
            for key, v in energy_values.items():
                _put(g[key], k, v)
        # Two flushes: the frame's data and metadata reach the file before the frame is declared
        # complete; HDF5 orders nothing within one flush.
        self._file.flush()
        self._file.attrs["n_frames"] = np.int64(k + 1)
        self._file.flush()
        self._n_frames = k + 1
        if self._xdmf is not None:
            self._xdmf.add_frame(k, values["time"])
        return k

    def _fix_energy_keys(self, keys: list) -> None:
        """Create the ``/energy`` datasets for ``keys`` (the first frame's); no keys: no energy."""
        g = self._file["energy"]
        for name in list(g):
            del g[name]
        for key in ("time", *keys) if keys else ():
            _create_series(g, key, (), np.float64)
        g.attrs["keys"] = json.dumps(keys)
        self._energy_keys = keys

    def _check_energy(self, energy) -> dict:
        """Energy terms as floats in the file's key order; the keys are fixed by the first frame."""
        given = {} if energy is None else {str(k): float(v) for k, v in dict(energy).items()}
        if "time" in given:
            raise ValueError("'time' is reserved in the energy group; use another key")
        if self._energy_keys is None:
            return given
        if set(given) != set(self._energy_keys):
            raise ValueError(f"{self.path}: energy keys are fixed by the first frame to "
                             f"{self._energy_keys}, got {sorted(given)}")
        return {key: given[key] for key in self._energy_keys}

    # ------------------------------------------------------------------ closing
    def close(self) -> None:
        """Regenerate the XDMF files (if any) and close the HDF5 file. Safe to call twice."""
        if self._file is None:
            return
        try:
            if self._xdmf is not None:
                self._xdmf.rewrite()
        finally:
            if self._xdmf is not None:
                self._xdmf.close()
            self._file.close()
            self._file = None

    def __enter__(self) -> "TrajectoryWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ----------------------------------------------------------------------------- readers
@dataclasses.dataclass
class Trajectory:
    """A whole trajectory in memory (see the module docstring for the layout)."""
    attrs: dict        #: file attributes (JSON ones as stored strings)
    parameters: dict   #: decoded ``parameters`` attribute
    model: dict        #: ``/model`` datasets by name
    frames: dict       #: ``/frames`` datasets, first ``n_frames`` rows
    energy: dict       #: ``/energy`` datasets (``time`` then the caller's keys), first ``n_frames`` rows
    n_frames: int
    #: decoded ``/model`` attributes: gravity, local_damping, materials (dicts), node_names
    model_attrs: dict = dataclasses.field(default_factory=dict)
    path: str = ""

    @property
    def units(self) -> dict:
        return json.loads(self.attrs["units"])


def read_trajectory(path) -> Trajectory:
    """Read a whole trajectory, trusting ``n_frames`` (a half-written last frame is never returned)."""
    with open_trajectory(path) as f:
        n = _n_frames(f, path)
        attrs = {k: _py(v) for k, v in f.attrs.items()}
        g = _group(f, "model", path)
        model = {k: ds[()] for k, ds in g.items() if isinstance(ds, h5py.Dataset)}
        fg = _group(f, "frames", path)
        frames = {name: _rows(fg, name, n, path) for name in FRAME_DATASETS
                  if name in fg or name not in OPTIONAL_FRAME_DATASETS}
        eg = _group(f, "energy", path)
        keys = _energy_keys(eg) or []
        energy = {name: _rows(eg, name, n, path) for name in (["time", *keys] if keys else [])}
        return Trajectory(attrs=attrs, parameters=json.loads(attrs.get("parameters", "{}")), model=model,
                          frames=frames, energy=energy, n_frames=n, model_attrs=_model_settings(g, path),
                          path=str(path))


def load_model(path) -> Model:
    """Rebuild the :class:`~prism.model.Model` stored in a trajectory (materials and node names too)."""
    with open_trajectory(path) as f:
        g = _group(f, "model", path)
        settings = _model_settings(g, path)
        kwargs = {}
        for fl in dataclasses.fields(Model):
            if fl.name in _MODEL_SETTINGS:
                continue
            if fl.name in g:
                kwargs[fl.name] = g[fl.name][()]
            elif fl.name == "gravity":
                kwargs[fl.name] = settings["gravity"]
            elif fl.name in OPTIONAL_MODEL_DATASETS:
                continue                       # a file from before bond plasticity: elastic bonds
            else:
                raise TrajectoryFormatError(f"{path}: incomplete PRISM trajectory: dataset "
                                            f"/model/{fl.name} is missing")
        return Model(**kwargs, local_damping=settings["local_damping"],
                     materials=tuple(Material(**m) for m in settings["materials"]),
                     node_names=settings["node_names"])


def load_state(path, frame: int = -1) -> State:
    """The :class:`~prism.state.State` saved at ``frame`` (negative: counted from the last complete one)."""
    with open_trajectory(path) as f:
        n = _n_frames(f, path)
        k = frame + n if frame < 0 else frame
        if not 0 <= k < n:
            raise IndexError(f"{path}: frame {frame} out of range, the trajectory has {n} frames")
        g = _group(f, "frames", path)
        row = {name: _rows(g, name, n, path, index=k) for name in FRAME_DATASETS
               if name in g or name not in OPTIONAL_FRAME_DATASETS}
        return State(pos=row["pos"], vel=row["vel"], quat=row["quat"], angmom=row["angmom"],
                     bond_broken=row["bond_broken"], time=float(row["time"]), step=int(row["step"]),
                     work_external=float(row["work_external"]), dissipated=float(row["dissipated"]),
                     plastic_work=float(row.get("plastic_work", 0.0)),
                     bond_plastic_elongation=row.get("bond_plastic_elongation"),
                     bond_plastic_path=row.get("bond_plastic_path"),
                     bond_axial_force=row.get("bond_axial_force"), bond_break_log=row.get("bond_break_log"))
