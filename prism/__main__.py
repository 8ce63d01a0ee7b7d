"""``python -m prism [info] [--json]``: how PRISM runs on this machine.

Versions of Python and the libraries, the CPU and the features Numba compiles for, cores and Numba
threads, the threading layer in use and why, whether the kernel cache is warm for this source
tree (its location and size), and whether PRISM's compile-time fix of Numba's inliner is installed.
"""
from __future__ import annotations

import argparse
import json
import sys


def _lines(info: dict) -> list[str]:
    cache = info["kernel_cache"]
    warm = {True: "warm (compiled from this source tree)", False: "cold: the first run compiles the kernels "
            "(minutes)", None: "unknown (this Numba version)"}[cache["warm"]]
    feats = info["compile_target"]["features"]
    return [
        f"PRISM {info['prism']}",
        f"  python {info['python']}, numpy {info['numpy']}, numba {info['numba']}, llvmlite {info['llvmlite']}, "
        f"scipy {info['scipy']}, h5py {info['h5py']}",
        f"  platform      {info['platform']}",
        f"  cpu           {info['cpu']}",
        f"  compiles for  {info['compile_target']['cpu_name']} ({len(feats)} features: "
        f"{' '.join(f for f in feats if f.startswith(('avx', 'sse4', 'fma', 'bmi')))} ...)",
        f"  cores         {info['cores']} in the machine, {info['cores_available']} available to this process",
        f"  threads       {info['threads']} ({info['threads_reason']}; Numba's maximum {info['numba_num_threads']})",
        f"  threading     {info['threading_layer']}" + (f" (oneTBB {info['tbb_runtime']})" if info.get("tbb_runtime")
                                                       else "") + f": {info['threading_layer_reason']}",
        f"  layers here   {', '.join(info['layers_available'])}",
        *([f"  OpenMP wait   {info['omp_wait_policy']}"] if info["threading_layer"] == "omp" else []),
        f"  kernel cache  {warm}",
        f"                {cache['files']} files, {cache['bytes'] / 1e6:.1f} MB in "
        + ", ".join(cache["directories"]),
        f"  inlining      {info['numba_inlining']['reason']}",
    ]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m prism", description=__doc__.split("\n\n")[0].split(": ", 1)[1],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("command", nargs="?", default="info", choices=["info"], help="what to report")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    a = ap.parse_args(argv)
    from .runtime import runtime_info
    info = runtime_info()
    if a.json:
        print(json.dumps(info))
    else:
        print("\n".join(_lines(info)))
    sys.stdout.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
