"""How PRISM runs on this machine: Numba's threading layer, the thread count, and a report of both.

**Threading layer.** Numba runs ``parallel=True`` kernels on one of three layers and fixes it at
the first parallel kernel; left alone it takes TBB whenever a TBB runtime happens to be installed.
PRISM chooses instead, when ``prism`` is imported (:func:`choose_threading_layer`): OpenMP where
Numba's OpenMP layer loads, otherwise the workqueue layer (always built into Numba). Reasons, from
``benchmarks/threading_layers.py`` (docs/performance.md): a PRISM step opens several short parallel
regions (the node loops, the contact kernel and its prologue, the bonds, the reductions), and
Numba's TBB layer builds a new ``tbb::task_arena`` for every region; with oneTBB before 2021.11 the
cost of that grows with every region opened before (Debian 12's oneTBB 2021.8: 44 µs per region
over the first 5,000 regions, 479 µs over the eighth 5,000, so the gabion fill slows to a crawl),
and the workqueue layer wakes its threads through a condition variable (~85 µs per region).

A user's explicit choice wins: ``NUMBA_THREADING_LAYER`` set in the environment, or
``numba.config.THREADING_LAYER`` set before importing ``prism``; so does a layer already started
before ``prism`` was imported. PRISM says which layer runs and why (:func:`runtime_info`,
``python -m prism info``, every scene's and benchmark's JSON).

**Thread count** (:func:`configure_threads`, run by every :class:`prism.simulation.Simulation`).
The cores this process may use (its CPU affinity and cgroup v2 quota: a container's quota, which
Numba's own default does not see) divided by the number of PRISM processes sharing the machine
(``PRISM_PROCESSES``, or pytest-xdist's worker count), at least one; ``NUMBA_NUM_THREADS`` set
explicitly wins. On a TBB layer with oneTBB before 2021.11 PRISM runs on one thread (its regions
then cost < 1 µs and do not grow) and says so on stderr. PRISM's results never depend on the thread
count: its parallel ranges are fixed by the scene, not by the threads (docs/performance.md).

For OpenMP PRISM also sets libgomp's spin count (``GOMP_SPINCOUNT``, before libgomp loads, unless
the user set it or ``OMP_WAIT_POLICY``): a short spin, which keeps a step's regions cheap on an idle
machine without making every region wait for a spinning thread on a busy one
(``OMP_SPIN_COUNT_DEFAULT``).

OpenMP (GNU libgomp) is not fork-safe: a process that forks after running PRISM's parallel kernels
must not run them in the child (use the ``spawn`` start method of :mod:`multiprocessing`, as Dask's
worker processes do); Numba stops such a child with a message.
"""
from __future__ import annotations

import ctypes
import os
import platform
import sys

import numba

__all__ = ["choose_threading_layer", "configure_threads", "ensure_threads_configured", "runtime_info", "summary",
           "available_cores", "tbb_runtime", "TBB_GROWING_REGION_COST_BEFORE", "PROCESSES_ENV",
           "OMP_SPIN_COUNT_DEFAULT"]

#: oneTBB's runtime interface version from which Numba's per-region task arenas no longer grow in
#: cost (oneTBB 2021.11; measured on 2021.8, 2021.9, 2021.10: growing; 2021.11 … 2023.2: flat)
TBB_GROWING_REGION_COST_BEFORE = 12110
#: environment variable: how many PRISM processes share this machine (the thread count is divided)
PROCESSES_ENV = "PRISM_PROCESSES"

#: OpenMP's wait when the user sets none: an idle thread spins this many times, then sleeps
#: (libgomp's GOMP_SPINCOUNT; its default, 300,000, keeps a thread spinning for milliseconds: on
#: cores that other processes also use, every region then waits for a spinning thread's time
#: slice, up to 30x slower steps; sleeping at once (OMP_WAIT_POLICY=PASSIVE) makes every region
#: wake a sleeping core, ~50 us on a VM, 2x slower steps on an idle machine. 1,000 spins bridge the
#: gaps between the regions of a step and no more: docs/performance.md, "Threading layers")
OMP_SPIN_COUNT_DEFAULT = 1000

_LAYER_ENV = "NUMBA_THREADING_LAYER"
_OMP_WAIT_MARK = "PRISM_SET_GOMP_SPINCOUNT"       # marks PRISM's own setting for its child processes
_THREADS_ENV = "NUMBA_NUM_THREADS"
#: what choose_threading_layer decided: (requested layer or None, reason)
_choice = {"requested": None, "reason": "not chosen yet", "by": None, "omp_wait": None}
_threads = {"count": None, "reason": "not configured yet", "warned": False}


def _layer_started() -> bool:
    try:
        from numba.np.ufunc import parallel
        return bool(parallel._is_initialized)
    except (ImportError, AttributeError):
        return False


def _layer_loads(name: str) -> bool:
    """Whether Numba's threading layer ``name`` ("omp", "workqueue", "tbb") can be loaded here."""
    try:
        __import__("numba.np.ufunc." + {"omp": "omppool", "tbb": "tbbpool", "workqueue": "workqueue"}[name])
        return True
    except Exception:        # ImportError, OSError from a missing runtime library, Numba's own checks
        return False


def _libgomp_loaded() -> bool:
    try:
        with open("/proc/self/maps") as f:
            return "libgomp" in f.read()
    except OSError:
        return False


def _set_omp_wait_policy() -> str:
    """OpenMP's wait, set before libgomp loads (it reads its environment once, when it is
    loaded); returns what applies, for the report."""
    ours = f"GOMP_SPINCOUNT={OMP_SPIN_COUNT_DEFAULT} (PRISM's default)"
    if os.environ.get(_OMP_WAIT_MARK) and os.environ.get("GOMP_SPINCOUNT") == os.environ[_OMP_WAIT_MARK]:
        return ours                                  # inherited from a PRISM parent process
    for name in ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT"):
        if os.environ.get(name):
            return f"{name}={os.environ[name]} set in the environment"
    if _libgomp_loaded():
        return "libgomp's default (it was loaded before PRISM)"
    os.environ["GOMP_SPINCOUNT"] = os.environ[_OMP_WAIT_MARK] = str(OMP_SPIN_COUNT_DEFAULT)
    return ours


def choose_threading_layer() -> dict:
    """Choose Numba's threading layer for this process (before any parallel kernel runs): the
    user's explicit choice if there is one, else OpenMP if it loads, else workqueue; for OpenMP also
    its spin count (``OMP_SPIN_COUNT_DEFAULT`` unless the user set a wait policy or spin count). Returns
    ``{"requested", "reason", "by", "omp_wait"}`` ("by": "user", "prism" or "already running")."""
    explicit = os.environ.get(_LAYER_ENV)
    if (explicit or "omp") == "omp" and not _layer_started():
        _choice["omp_wait"] = _set_omp_wait_policy()
    configured = str(numba.config.THREADING_LAYER)
    if _layer_started():
        _choice.update(requested=None, by="already running",
                       reason="a threading layer was already running before PRISM was imported")
    elif explicit:
        _choice.update(requested=explicit, by="user", reason=f"{_LAYER_ENV}={explicit} set in the environment")
    elif configured != "default":
        _choice.update(requested=configured, by="user",
                       reason=f"numba.config.THREADING_LAYER = {configured!r} set before PRISM was imported")
    elif _layer_loads("omp"):
        numba.config.THREADING_LAYER = "omp"
        _choice.update(requested="omp", by="prism",
                       reason="PRISM's choice: OpenMP loads here (with a short spin its regions open in "
                              "about 1 us and it does not stall on a busy machine; docs/performance.md)")
    else:
        numba.config.THREADING_LAYER = "workqueue"
        _choice.update(requested="workqueue", by="prism",
                       reason="PRISM's choice: workqueue (Numba's OpenMP layer does not load here)")
    return dict(_choice)


def _reassert_choice() -> None:
    # Numba re-reads its whole configuration from the environment when a NUMBA_* variable changed
    # since the last read, which resets a programmatic THREADING_LAYER to "default"
    if _choice["by"] == "prism" and not _layer_started() and numba.config.THREADING_LAYER == "default":
        numba.config.THREADING_LAYER = _choice["requested"]


def available_cores() -> int:
    """Cores this process may run on: its CPU affinity, capped by a cgroup v2 CPU quota."""
    try:
        n = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        n = os.cpu_count() or 1
    try:
        with open("/sys/fs/cgroup/cpu.max") as f:
            quota, period = f.read().split()[:2]
        if quota != "max":
            n = min(n, max(1, int(float(quota) / float(period))))
    except (OSError, ValueError):
        pass
    return max(1, n)


def _processes_sharing() -> tuple[int, str]:
    for name in (PROCESSES_ENV, "PYTEST_XDIST_WORKER_COUNT"):
        text = os.environ.get(name)
        if text:
            try:
                n = int(text)
            except ValueError:
                raise ValueError(f"{name} must be a positive integer, got {text!r}") from None
            if n < 1:
                raise ValueError(f"{name} must be a positive integer, got {text!r}")
            return n, f"{name}={n}"
    return 1, ""


def tbb_runtime(lib_dir=None) -> tuple[str, int] | None:
    """(version string, runtime interface version) of the oneTBB library loaded in this process,
    or None if none is loaded; with ``lib_dir``, of the ``libtbb.so.12`` in that directory (loaded
    to ask it), or None if there is none that loads."""
    try:
        if lib_dir is None:
            lib = ctypes.CDLL("libtbb.so.12", mode=getattr(os, "RTLD_NOLOAD", 0) | ctypes.RTLD_GLOBAL)
        else:
            lib = ctypes.CDLL(os.path.join(str(lib_dir), "libtbb.so.12"))
    except OSError:
        return None
    try:
        lib.TBB_runtime_version.restype = ctypes.c_char_p
        return lib.TBB_runtime_version().decode(), int(lib.TBB_runtime_interface_version())
    except (AttributeError, OSError):
        return None


def configure_threads(processes: int | None = None) -> int:
    """Set Numba's thread count for this (calling) thread and return it; starts the threading layer.

    ``processes``: how many PRISM processes share the machine (default: ``PRISM_PROCESSES``, or
    pytest-xdist's worker count, else 1). The count is ``available_cores() // processes`` (at
    least 1, at most Numba's ``NUMBA_NUM_THREADS``), unless ``NUMBA_NUM_THREADS`` is set in the
    environment; on a TBB layer with an oneTBB runtime before 2021.11 it is 1 (with a notice on
    stderr), unless ``NUMBA_NUM_THREADS`` is set."""
    _reassert_choice()
    if processes is None:
        processes, why = _processes_sharing()
    else:
        if isinstance(processes, bool) or int(processes) != processes or processes < 1:
            raise ValueError(f"processes must be a positive integer, got {processes!r}")
        processes, why = int(processes), f"processes={int(processes)}"
    limit = int(numba.config.NUMBA_NUM_THREADS)
    cores = available_cores()
    if os.environ.get(_THREADS_ENV):
        count, reason = limit, f"{_THREADS_ENV}={limit} set in the environment"
    else:
        count = max(1, min(limit, cores // processes))
        reason = f"{cores} available core{'s' if cores != 1 else ''}" + (f" shared by {why}" if why else "")
    numba.set_num_threads(count)            # starts the layer: from here on it is fixed
    if numba.threading_layer() == "tbb":
        tbb = tbb_runtime()
        if tbb is not None and tbb[1] < TBB_GROWING_REGION_COST_BEFORE:
            if not os.environ.get(_THREADS_ENV):
                count = 1
                numba.set_num_threads(1)
                reason = f"one thread: oneTBB {tbb[0]} (before 2021.11) on the TBB layer"
            if not _threads["warned"]:
                _threads["warned"] = True
                print(f"PRISM: Numba's TBB threading layer with oneTBB {tbb[0]} opens every parallel region "
                      f"slower than the one before; PRISM runs on {count} thread{'s' if count != 1 else ''}. "
                      f"Unset {_LAYER_ENV} (PRISM then uses OpenMP) or install oneTBB >= 2021.11.",
                      file=sys.stderr, flush=True)
    _threads.update(count=count, reason=reason)
    return count


def ensure_threads_configured() -> None:
    """:func:`configure_threads` once per process (what every Simulation calls): a thread count set
    later by the user (``numba.set_num_threads``) is left alone."""
    if _threads["count"] is None:
        configure_threads()


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def summary() -> dict:
    """The few facts that a figure must carry: threading layer (and why), threads, CPU. Starts the
    threading layer if it has not started (``configure_threads``)."""
    ensure_threads_configured()
    out = {"threading_layer": numba.threading_layer(), "threading_layer_reason": _choice["reason"],
           "omp_wait_policy": _choice["omp_wait"],
           "threads": numba.get_num_threads(), "threads_reason": _threads["reason"],
           "cores_available": available_cores(), "cpu": _cpu_model()}
    if out["threading_layer"] == "tbb":
        tbb = tbb_runtime()
        out["tbb_runtime"] = None if tbb is None else tbb[0]
    return out


def runtime_info() -> dict:
    """Everything ``python -m prism info`` reports: versions, CPU and the features Numba compiles
    for, cores and threads, the threading layer and why, the kernel cache (see
    :func:`prism.kernel_cache.cache_status`)."""
    import h5py
    import llvmlite
    import llvmlite.binding as llvm
    import numpy
    import scipy

    from . import __version__
    from .kernel_cache import cache_status
    from .numba_inlining import status as inlining_status
    info = {"prism": __version__, "python": sys.version.split()[0], "numpy": numpy.__version__,
            "numba": numba.__version__, "llvmlite": llvmlite.__version__, "scipy": scipy.__version__,
            "h5py": h5py.__version__, "platform": platform.platform()}
    info.update(summary())
    cpu_name = numba.config.CPU_NAME or llvm.get_host_cpu_name()
    try:
        features = numba.config.CPU_FEATURES or llvm.get_host_cpu_features().flatten()
    except RuntimeError:
        features = ""
    info["compile_target"] = {"cpu_name": cpu_name,
                              "features": sorted(f[1:] for f in features.split(",") if f.startswith("+"))}
    info["cores"] = os.cpu_count()
    info["numba_num_threads"] = int(numba.config.NUMBA_NUM_THREADS)
    info["layers_available"] = [name for name in ("omp", "tbb", "workqueue") if _layer_loads(name)]
    info["kernel_cache"] = cache_status()
    info["numba_inlining"] = inlining_status()
    return info
