"""Input/output: HDF5 trajectories (:mod:`prism.io.trajectory`) and their XDMF companion for ParaView
(:mod:`prism.io.xdmf`)."""
from .trajectory import (FORMAT, FORMAT_VERSION, UNITS, Trajectory, TrajectoryFormatError, TrajectoryTruncatedError,
                         TrajectoryWriteError, TrajectoryWriter, check_output_path, load_model, load_state,
                         open_trajectory, read_trajectory)
from .xdmf import XDMF_LAYOUTS, write_xdmf, xdmf_topology

__all__ = ["FORMAT", "FORMAT_VERSION", "UNITS", "Trajectory", "TrajectoryFormatError", "TrajectoryTruncatedError",
           "TrajectoryWriteError", "TrajectoryWriter", "check_output_path",
           "load_model", "load_state", "open_trajectory", "read_trajectory", "XDMF_LAYOUTS", "write_xdmf",
           "xdmf_topology"]
