"""Shared helpers of the benchmark scripts: machine description, JSON output, tables."""
from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"


def machine() -> dict:
    import numba
    import scipy
    import prism
    from prism.runtime import summary
    root = Path(prism.__file__).resolve().parents[1]
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                                text=True, timeout=10).stdout.strip() or None
        dirty = bool(subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                                    capture_output=True, text=True, timeout=10).stdout.strip())
    except (OSError, subprocess.SubprocessError):
        commit, dirty = None, None
    # summary(): CPU, threading layer (and why), threads: how every figure ran
    return {"cores": os.cpu_count(), "python": sys.version.split()[0],
            "numpy": np.__version__, "numba": numba.__version__, "scipy": scipy.__version__,
            "platform": platform.platform(), "date": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
            "prism_path": str(Path(prism.__file__).resolve().parent), "git_commit": commit,
            "git_dirty": dirty, "loadavg": loadavg(), **summary()}


def loadavg() -> list | None:
    """The 1, 5 and 15 minute load averages (None where the OS does not give them)."""
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except (AttributeError, OSError):
        return None


def _status_kb(key: str) -> int | None:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(key + ":"):
                    return int(line.split()[1])
    except OSError:
        pass
    return None


class PeakRSS:
    """Peak resident set size of this process during a ``with`` block.

    On Linux the kernel's high-water mark is reset at entry (``/proc/self/clear_refs`` = 5) and read
    (``VmHWM``) at exit, so ``peak_bytes`` is the block's own peak and ``increase_bytes`` its rise over
    the resident size at entry (``method`` = "VmHWM reset"). Elsewhere ``resource.getrusage`` max RSS,
    the whole process's high-water mark so far (``method`` = "ru_maxrss, process lifetime")."""

    def __enter__(self):
        self.method = "ru_maxrss, process lifetime"
        try:
            with open("/proc/self/clear_refs", "w") as f:
                f.write("5")
            if _status_kb("VmHWM") is not None:
                self.method = "VmHWM reset"
        except OSError:
            pass
        self.start_bytes = 1024 * (_status_kb("VmRSS") or 0)
        return self

    def __exit__(self, *exc):
        if self.method == "VmHWM reset":
            self.peak_bytes = 1024 * _status_kb("VmHWM")
        else:
            import resource
            kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
            self.peak_bytes = kb * (1 if sys.platform == "darwin" else 1024)
        self.increase_bytes = max(self.peak_bytes - self.start_bytes, 0)
        return False


def nbytes(*objs) -> int:
    total = 0
    for o in objs:
        arrays = o.arrays() if hasattr(o, "arrays") else o
        total += sum(a.nbytes for a in arrays.values())
    return total


def write(name: str, payload: dict, path: str | None = None) -> Path:
    out = Path(path) if path else RESULTS / f"{name}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    payload = {"benchmark": name, "machine": machine(), **payload}
    out.write_text(json.dumps(payload, indent=2) + "\n")
    return out


def table(rows: list[dict], columns: list[tuple[str, str, str]]) -> str:
    """Markdown table; columns = (key, header, format)."""
    head = "| " + " | ".join(h for _, h, _ in columns) + " |"
    sep = "|" + "|".join("---:" for _ in columns) + "|"
    body = ["| " + " | ".join(format(r[k], f) for k, _, f in columns) + " |" for r in rows]
    return "\n".join([head, sep, *body])
