"""Machine probe: how fast this machine is *now*, to read a benchmark figure against.

    python benchmarks/machine_probe.py [--seconds T] [--json FILE]

On a shared virtual machine the same run can be up to 2x slower at one time than at another
(docs/performance.md, "The machine"). The probe times three
small kernels that do not depend on PRISM, each a few tens of milliseconds:

- ``compute_2t_ms`` / ``compute_1t_ms``: a square-root loop over a private 32 kB array per thread,
  in a parallel region of two chunks with two threads and with one (L1-resident: the cores' own
  speed; ``thread_scaling`` = 1t / 2t, about 2 when both vCPUs are there);
- ``chase_4mb_ns``: a random pointer chase through 4 MiB, one cache line per step (the latency of
  the L2/L3 cache the machine's neighbours share).

``contact_speed.py`` records a probe before and after its runs (``probe_before``, ``probe_after`` in
its JSON). With ``--seconds T`` the probe is repeated for T seconds and the series printed: one
sample every ~0.1 s.
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numba
import numpy as np
from numba import njit, prange

from prism.runtime import summary        # PRISM's threading layer, as in every PRISM run


@njit(cache=True)
def _sqrt_sum(x, reps):
    s = 0.0
    for r in range(reps):
        for i in range(x.size):
            s += np.sqrt(x[i] * x[i] + r)
    return s


@njit(parallel=True, cache=True)
def _compute(xs, reps):
    out = np.zeros(xs.shape[0])
    for t in prange(xs.shape[0]):
        out[t] = _sqrt_sum(xs[t], reps)
    return out


@njit(cache=True)
def _chase(nxt, steps):
    i = 0
    for _ in range(steps):
        i = nxt[i]
    return i


_RNG = np.random.default_rng(0)
_XS = _RNG.random((2, 4000))
_LINES = 4 * 2 ** 20 // 64
_perm = _RNG.permutation(_LINES)
_RING = np.zeros(_LINES * 8, np.int64)
_RING[_perm * 8] = np.roll(_perm, -1) * 8


def _time(f, n):
    t0 = time.perf_counter()
    for _ in range(n):
        f()
    return (time.perf_counter() - t0) / n


def probe() -> dict:
    """One sample (about 0.1 s after the first call, which compiles or loads the kernels)."""
    _compute(_XS, 1)
    _chase(_RING, 10)
    threads = numba.get_num_threads()
    c2 = _time(lambda: _compute(_XS, 100), 10)
    numba.set_num_threads(1)
    try:
        c1 = _time(lambda: _compute(_XS, 100), 5)
    finally:
        numba.set_num_threads(threads)
    steps = 100_000
    chase = _time(lambda: _chase(_RING, steps), 3) / steps
    return {"compute_2t_ms": round(1e3 * c2, 3), "compute_1t_ms": round(1e3 * c1, 3),
            "thread_scaling": round(c1 / c2, 3), "chase_4mb_ns": round(1e9 * chase, 1),
            "threads": threads}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=0.0, help="repeat for T seconds and print the series")
    ap.add_argument("--json", default=None, help="write the samples to FILE")
    a = ap.parse_args(argv)
    if a.seconds < 0:
        ap.error("--seconds needs T >= 0")
    samples = [probe()]
    t_end = time.time() + a.seconds
    while time.time() < t_end:
        samples.append(probe())
    for s in samples:
        print(json.dumps(s))
    if len(samples) > 1:
        for k in ("compute_2t_ms", "thread_scaling", "chase_4mb_ns"):
            v = np.array([s[k] for s in samples])
            print(f"{k}: min {v.min():g} median {np.median(v):g} max {v.max():g}", file=sys.stderr)
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"benchmark": "machine_probe", "runtime": summary(), "samples": samples}, f, indent=2)


if __name__ == "__main__":
    main()
