"""XDMF 3 companion of a PRISM trajectory, so ParaView (and VisIt, meshio) open it directly.

``write_xdmf("run.h5")`` writes ``run.xdmf`` beside the HDF5 file. It holds no data: every array is a
reference ``run.h5:/path`` (file name relative to the XDMF file), so open the ``.xdmf`` in ParaView
(reader "Xdmf3 Reader") with the ``.h5`` next to it.

Structure
---------
One temporal collection (``GridType="Collection" CollectionType="Temporal"``) with one uniform grid
per complete frame k, each with

* ``<Time Value=...>``: ``/frames/time[k]`` [s];
* ``<Topology TopologyType="Mixed">`` from ``/xdmf/topology``: every bond (``/model/bond_nodes``) as a
  2-node polyline (XDMF ids ``2 2 i j``) then every pfacet (``/model/facet_nodes``) as a triangle
  (``4 i j k``). A model without bonds and pfacets gets a ``Polyvertex`` topology of all nodes;
* ``<Geometry GeometryType="XYZ">``: the node positions of frame k [m];
* node attributes ``velocity`` (Vector, frame k, m/s) and ``radius`` (Scalar, ``/model/node_radius``,
  m; e.g. for ParaView's Glyph filter, spheres scaled by radius, which shows every node as a ball).

Nodes are drawn through the cells that use them (bonds, pfacets). They are deliberately not added as
``Polyvertex`` cells to the mixed topology: ParaView's XDMF 3 reader expects ``1 <count> i`` for them
and meshio 5.3 expects ``1 i``, so no encoding is read correctly by both.

Layouts of frame k's positions and velocities
---------------------------------------------
``layout="views"`` (default)
    Plain ``Format="HDF"`` references to ``/xdmf/pos/<k>`` and ``/xdmf/vel/<k>``, HDF5 *virtual*
    datasets mapping row k of ``/frames/pos`` and ``/frames/vel`` (nothing is copied). Every XDMF
    reader built on HDF5 ≥ 1.10 handles them, including meshio's ``TimeSeriesReader``, and loads one
    frame at a time. Creating the views needs write access to the HDF5 file (once; they are kept).
    (meshio's ``read_points_cells()`` reads the geometry of the first grid only; for frame k set
    ``reader.mesh_grid = reader.collection[k]`` first, or use :func:`~prism.io.read_trajectory`.)
``layout="hyperslab"``
    ``DataItem ItemType="HyperSlab"`` selecting row k of ``run.h5:/frames/pos`` (start ``k 0 0``,
    stride ``1 1 1``, count ``1 n 3``); the source is declared with k + 1 rows. Pure XDMF, nothing
    added to the HDF5 file but ``/xdmf/topology``. meshio 5.3 cannot read hyperslabs, and ParaView's
    XDMF 3 library reads the whole source array (k + 1 frames) to extract one row, so this is slower
    for long runs.

The :class:`~prism.io.trajectory.TrajectoryWriter` keeps the file current after every frame (appending
one grid, O(1)) and rewrites it on close; after a killed run, call :func:`write_xdmf` again.
"""
from __future__ import annotations

import os
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

import h5py
import numpy as np

from .trajectory import _group, _n_frames, _rows, open_trajectory

__all__ = ["write_xdmf", "xdmf_topology", "XdmfSeries", "XDMF_LAYOUTS"]

XDMF_LAYOUTS = ("views", "hyperslab")
TOPOLOGY = "/xdmf/topology"
XDMF_POLYLINE, XDMF_TRIANGLE = 2, 4      # XDMF mixed-topology cell type ids
_TAIL = "    </Grid>\n  </Domain>\n</Xdmf>\n"
_INDENT = "      "


def xdmf_topology(bond_nodes: np.ndarray, facet_nodes: np.ndarray, n_nodes: int):
    """XDMF connectivity of a model: ``(topology_type, int64 array, number_of_elements)``.

    ``"Mixed"``: ``[2, 2, i, j]`` per bond then ``[4, i, j, k]`` per pfacet, flattened. Without bonds
    and pfacets: ``"Polyvertex"`` with an ``(n, 1)`` array of all nodes.
    """
    bond_nodes = np.asarray(bond_nodes, dtype=np.int64).reshape(-1, 2)
    facet_nodes = np.asarray(facet_nodes, dtype=np.int64).reshape(-1, 3)
    nb, nf = len(bond_nodes), len(facet_nodes)
    if nb + nf == 0:
        return "Polyvertex", np.arange(n_nodes, dtype=np.int64).reshape(n_nodes, 1), n_nodes
    lines = np.empty((nb, 4), dtype=np.int64)
    lines[:, 0] = XDMF_POLYLINE
    lines[:, 1] = 2
    lines[:, 2:] = bond_nodes
    tris = np.empty((nf, 4), dtype=np.int64)
    tris[:, 0] = XDMF_TRIANGLE
    tris[:, 1:] = facet_nodes
    return "Mixed", np.concatenate([lines.ravel(), tris.ravel()]), nb + nf


def _view_name(quantity: str, k: int) -> str:
    return f"/xdmf/{quantity}/{k:06d}"


def _data_item(ref: str, h5path: str, shape, dtype) -> str:
    kind = {"f": "Float", "i": "Int", "u": "UInt"}[np.dtype(dtype).kind]
    dims = " ".join(str(int(d)) for d in shape)
    return (f'<DataItem Dimensions="{dims}" DataType="{kind}" Precision="{np.dtype(dtype).itemsize}" '
            f'Format="HDF">{escape(ref)}:{h5path}</DataItem>')


class XdmfSeries:
    """The XDMF file of an open trajectory (h5py file), rewritten in full or extended by one frame.

    Used by :class:`~prism.io.trajectory.TrajectoryWriter`; :func:`write_xdmf` is the one-call form.
    """

    def __init__(self, h5file: h5py.File, h5_path, xdmf_path=None, layout: str = "views"):
        if layout not in XDMF_LAYOUTS:
            raise ValueError(f"layout must be one of {XDMF_LAYOUTS}, got {layout!r}")
        self.file = h5file
        self.h5_path = Path(h5_path)
        self.xdmf_path = Path(xdmf_path) if xdmf_path is not None else self.h5_path.with_suffix(".xdmf")
        self.layout = layout
        try:
            ref = os.path.relpath(self.h5_path.resolve(), self.xdmf_path.resolve().parent)
        except ValueError:                    # different drives: fall back to an absolute path
            ref = str(self.h5_path.resolve())
        self.ref = Path(ref).as_posix()
        self.n_nodes = int(_group(h5file, "model", self.h5_path)["node_mass"].shape[0])
        if self.n_nodes == 0:
            raise ValueError(f"{self.h5_path}: the model has no nodes, there is nothing to show")
        self._n_written = None               # grids in the XDMF file, when known
        self._topology_xml = None

    # ------------------------------------------------------------------ HDF5 side
    def missing(self) -> bool:
        """Whether the HDF5 file lacks the topology or views the XDMF file needs."""
        if TOPOLOGY not in self.file:
            return True
        if self.layout == "views":
            n = _n_frames(self.file, self.h5_path)
            return any(_view_name(q, k) not in self.file for k in range(n) for q in ("pos", "vel"))
        return False

    def prepare(self) -> None:
        """Create ``/xdmf/topology`` and the views of all complete frames if missing (needs r+)."""
        f = self.file
        if TOPOLOGY not in f:
            kind, conn, n_elements = xdmf_topology(f["model/bond_nodes"][()], f["model/facet_nodes"][()],
                                                   self.n_nodes)
            ds = f.create_dataset(TOPOLOGY, data=conn)
            ds.attrs["topology_type"] = kind
            ds.attrs["number_of_elements"] = np.int64(n_elements)
        for k in range(_n_frames(f, self.h5_path)):
            self.add_frame(k)

    def add_frame(self, k: int) -> None:
        """Create the views of frame k (``views`` layout; nothing for ``hyperslab``)."""
        if self.layout != "views":
            return
        for quantity in ("pos", "vel"):
            name = _view_name(quantity, k)
            if name in self.file:
                continue
            layout = h5py.VirtualLayout(shape=(self.n_nodes, 3), dtype=np.float64)
            # "." = this file, so the views survive renaming or moving the file
            source = h5py.VirtualSource(".", f"/frames/{quantity}", shape=(k + 1, self.n_nodes, 3),
                                        dtype=np.float64)
            layout[:] = source[k]
            self.file.create_virtual_dataset(name, layout)

    # ------------------------------------------------------------------ XML text
    def _head(self) -> str:
        return ('<?xml version="1.0" encoding="utf-8"?>\n'
                f'<!-- PRISM trajectory {escape(self.ref)}; regenerate with prism.io.write_xdmf -->\n'
                '<Xdmf Version="3.0">\n'
                '  <Domain>\n'
                '    <Grid Name="trajectory" GridType="Collection" CollectionType="Temporal">\n')

    def _frame_item(self, quantity: str, k: int) -> str:
        n = self.n_nodes
        if self.layout == "views":
            return _data_item(self.ref, _view_name(quantity, k), (n, 3), np.float64)
        pad = _INDENT + "      "
        return (f'<DataItem ItemType="HyperSlab" Type="HyperSlab" Dimensions="{n} 3">\n'
                f'{pad}<DataItem Dimensions="3 3" DataType="Int" Format="XML">'
                f'{k} 0 0 1 1 1 1 {n} 3</DataItem>\n'
                f'{pad}{_data_item(self.ref, f"/frames/{quantity}", (k + 1, n, 3), np.float64)}\n'
                f'{_INDENT}    </DataItem>')

    def _topology(self) -> str:
        """The ``<Topology>`` element (the same in every grid), read once from ``/xdmf/topology``."""
        if self._topology_xml is None:
            topo = self.file[TOPOLOGY]
            kind = str(topo.attrs["topology_type"])
            per = ' NodesPerElement="1"' if kind == "Polyvertex" else ""
            i = _INDENT
            self._topology_xml = (
                f'{i}  <Topology TopologyType="{kind}" '
                f'NumberOfElements="{int(topo.attrs["number_of_elements"])}"{per}>\n'
                f'{i}    {_data_item(self.ref, TOPOLOGY, topo.shape, topo.dtype)}\n'
                f'{i}  </Topology>\n')
        return self._topology_xml

    def _grid(self, k: int, time: float) -> str:
        i = _INDENT
        return (f'{i}<Grid Name="frame_{k:06d}" GridType="Uniform">\n'
                f'{i}  <Time Value={quoteattr(repr(float(time)))}/>\n'
                f'{self._topology()}'
                f'{i}  <Geometry GeometryType="XYZ">\n'
                f'{i}    {self._frame_item("pos", k)}\n'
                f'{i}  </Geometry>\n'
                f'{i}  <Attribute Name="velocity" AttributeType="Vector" Center="Node">\n'
                f'{i}    {self._frame_item("vel", k)}\n'
                f'{i}  </Attribute>\n'
                f'{i}  <Attribute Name="radius" AttributeType="Scalar" Center="Node">\n'
                f'{i}    {_data_item(self.ref, "/model/node_radius", (self.n_nodes,), np.float64)}\n'
                f'{i}  </Attribute>\n'
                f'{i}</Grid>\n')

    # ------------------------------------------------------------------ XDMF file
    def rewrite(self) -> Path:
        """Write the whole XDMF file for the complete frames (atomically: temp file + rename)."""
        n = _n_frames(self.file, self.h5_path)
        times = _rows(self.file["frames"], "time", n, self.h5_path)
        text = self._head() + "".join(self._grid(k, t) for k, t in enumerate(times)) + _TAIL
        tmp = self.xdmf_path.with_name(self.xdmf_path.name + ".tmp")
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, self.xdmf_path)
        self._n_written = n
        return self.xdmf_path

    def append(self, k: int, time: float) -> None:
        """Add the grid of frame k (the next one) before the closing tags, in a single write."""
        tail = _TAIL.encode()
        if self._n_written != k or not self.xdmf_path.is_file():
            self.rewrite()
            return
        with open(self.xdmf_path, "r+b", buffering=0) as fh:
            end = fh.seek(0, os.SEEK_END)
            if end >= len(tail):
                fh.seek(end - len(tail))
                if fh.read(len(tail)) == tail:
                    fh.seek(end - len(tail))
                    fh.write(self._grid(k, time).encode() + tail)
                    self._n_written = k + 1
                    return
        self.rewrite()


def write_xdmf(h5_path, xdmf_path=None, *, layout: str = "views") -> Path:
    """Write the XDMF 3 file of trajectory ``h5_path`` (default: same stem, ``.xdmf``); return its path.

    Lists the complete frames (``n_frames``), so it also regenerates the file of a killed run. The
    HDF5 file is opened read-only unless ``/xdmf/topology`` or frame views are missing.
    """
    h5_path = Path(h5_path)
    with open_trajectory(h5_path, "r") as f:
        series = XdmfSeries(f, h5_path, xdmf_path, layout)
        if not series.missing():
            return series.rewrite()
    with open_trajectory(h5_path, "r+") as f:
        series = XdmfSeries(f, h5_path, xdmf_path, layout)
        series.prepare()
        f.flush()
        return series.rewrite()
