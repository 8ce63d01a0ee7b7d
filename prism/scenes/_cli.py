"""Shared command-line plumbing of the scene modules (--dt, --json, --output, progress)."""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

__all__ = ["scene_parser", "parse_dt", "emit", "kernels_cached", "announce_compile"]


def parse_dt(text: str):
    if text == "auto":
        return "auto"
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"dt must be 'auto' or a number of seconds, got {text!r}")
    if not (np.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"dt must be positive, got {text!r}")
    return v


def scene_parser(prog: str, description: str) -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=prog, description=description,
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--dt", type=parse_dt, default="auto",
                    help="time step in seconds, or 'auto' (safety x critical estimate)")
    ap.add_argument("--force-dt", action="store_true",
                    help="run even if --dt exceeds the critical time step estimate")
    ap.add_argument("--output", metavar="FILE.h5", default=None,
                    help="write an HDF5 trajectory (and an XDMF file beside it for ParaView)")
    ap.add_argument("--frame-every", type=int, default=100, help="steps between trajectory frames")
    ap.add_argument("--json", action="store_true", help="print one JSON object with the results")
    ap.add_argument("--quiet", action="store_true", help="no progress on stderr")
    return ap


def _clean(o):
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, np.ndarray):
        return _clean(o.tolist())
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, float) and not np.isfinite(o):
        return None
    return o


def emit(result: dict, as_json: bool, text_lines) -> None:
    """Print the result as one JSON object (stdout) or as the given text lines. The JSON carries
    how the run ran (``runtime``: threading layer and why, threads, CPU; :func:`prism.runtime.summary`)."""
    if as_json:
        from ..runtime import summary
        print(json.dumps(_clean({**result, "runtime": summary()})))
    else:
        for line in text_lines:
            print(line)
    sys.stdout.flush()


def kernels_cached():
    """Whether Numba's on-disk cache holds the kernels compiled from this source tree (True/False),
    or None when that cannot be told (:func:`prism.kernel_cache.cache_status`)."""
    from ..kernel_cache import cache_status
    try:
        return cache_status()["warm"]
    except OSError:
        return None


def announce_compile(quiet: bool) -> None:
    """On stderr, before a scene starts: the first run of this source compiles the kernels, which
    takes minutes (260 s for the collision scene on a 2-core 2.00 GHz machine, measured)."""
    if not quiet and kernels_cached() is False:
        print("PRISM: first run of this source: compiling the Numba kernels (about 4 minutes on a 2-core "
              "2 GHz machine); they are cached in __pycache__ for later runs ...", file=sys.stderr, flush=True)
