"""Cold-cache compile time of a scene: which Numba kernels a first run compiles, and for how long.

    python tools/compile_time.py [--module prism.scenes.collision] [--json FILE] [--machine-code]
                                 [--against FILE] [-- SCENE ARGS]

The scene runs in a child process with an empty ``NUMBA_CACHE_DIR`` (a fresh temporary directory),
so nothing is served from the cache; a listener on Numba's ``numba:compile`` events records each
compilation (inclusive of the compilations nested in it) and, for the slowest, the time of each
compiler pass (``pipeline_times``: ``inline_inlinables`` is Numba's IR-level inlining of
``inline="always"`` callees). The table lists the top-level compilations and the nested ones that
take more than 1 s; the JSON holds all of them. Wall time includes the scene's run.

``--machine-code`` also records a digest of the machine code of every PRISM kernel the run compiled
(Numba's ``inspect_asm``, with the mangled symbol names, which carry per-compilation tags, and the
lengths of those names' strings left out); ``--against FILE`` compares them with another run's JSON
and lists the kernels whose code differs. Two trees, or one tree with and without
``PRISM_NUMBA_INLINE_COPY=numba`` (:mod:`prism.numba_inlining`), compiled to the same code when
none differs.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

if __package__ in (None, ""):     # run as a script: this worktree's prism, not an installed one
    sys.path[:0] = [str(Path(__file__).resolve().parent), str(Path(__file__).resolve().parents[1])]
    from _common import table, write  # noqa: E402
else:
    from ._common import table, write  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

# run in the child: record compile events, run the scene module, dump the records
_CHILD = r"""
import json, os, runpy, sys, time
import numba.core.event as ev
out_path, module, args = sys.argv[1], sys.argv[2], sys.argv[3:]
records, stack = [], []
class Listener(ev.Listener):
    def on_start(self, event):
        stack.append(time.perf_counter())
    def on_end(self, event):
        t0 = stack.pop()
        d = event.data or {}
        disp = d.get("dispatcher")
        f = getattr(disp, "py_func", None)
        name = f"{f.__module__}.{f.__qualname__}" if f is not None else str(disp)
        records.append({"name": name, "seconds": time.perf_counter() - t0, "depth": len(stack),
                        "dispatcher": disp})
ev.register("numba:compile", Listener())
sys.argv = [module] + args
t0 = time.perf_counter()
try:
    runpy.run_module(module, run_name="__main__")
except SystemExit:
    pass
wall = time.perf_counter() - t0
# compiler pass times of each compiled overload (the dispatcher keeps them in its metadata)
seen = {}
for r in records:
    disp = r.pop("dispatcher")
    key = id(disp)
    if key not in seen:
        passes = {}
        for cres in getattr(disp, "overloads", {}).values():
            for pipe in (getattr(cres, "metadata", None) or {}).get("pipeline_times", {}).values():
                for k, v in pipe.items():
                    passes[k] = passes.get(k, 0.0) + getattr(v, "run", 0.0)
        seen[key] = passes
    r["passes"] = {k: round(v, 3) for k, v in sorted(seen[key].items(), key=lambda kv: -kv[1])[:6]}
code = {}
if os.environ.get("PRISM_COMPILE_TIME_MACHINE_CODE"):
    import hashlib, importlib, pkgutil, re
    import prism
    from numba.core.registry import CPUDispatcher
    symbol, size = re.compile(r"_ZN[\w$.]+"), re.compile(r"^\s*\.size\s.*$", re.M)
    for info in pkgutil.walk_packages(prism.__path__, "prism."):
        mod = sys.modules.get(info.name)
        for name, obj in sorted(vars(mod).items()) if mod else ():
            if isinstance(obj, CPUDispatcher) and obj.py_func.__module__ == info.name:
                for sig in obj.signatures:
                    asm = size.sub("", symbol.sub("SYM", obj.inspect_asm(sig)))
                    code[f"{info.name}.{name}{sig}"] = hashlib.sha1(asm.encode()).hexdigest()
json.dump({"wall_s": wall, "compiles": records, "machine_code": code}, open(out_path, "w"))
"""


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--module", default="prism.scenes.collision", help="scene module to run cold")
    ap.add_argument("--json", help="write the results here (default tools/results/compile_time.json)")
    ap.add_argument("--machine-code", action="store_true",
                    help="record a digest of each compiled PRISM kernel's machine code")
    ap.add_argument("--against", help="a JSON of an earlier run (with --machine-code): list the kernels whose "
                                      "machine code differs (implies --machine-code)")
    ap.add_argument("scene_args", nargs="*", help="arguments of the scene (after --)")
    a = ap.parse_args(argv)
    a.machine_code = a.machine_code or bool(a.against)
    with tempfile.TemporaryDirectory(prefix="prism-nbcache-") as cache, \
            tempfile.NamedTemporaryFile(suffix=".json") as rec:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=str(ROOT) + os.pathsep
                   + os.environ.get("PYTHONPATH", ""))
        if a.machine_code:
            env["PRISM_COMPILE_TIME_MACHINE_CODE"] = "1"
        t0 = time.perf_counter()
        p = subprocess.run([sys.executable, "-c", _CHILD, rec.name, a.module, *a.scene_args], env=env,
                           cwd=str(ROOT), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        wall = time.perf_counter() - t0
        if p.returncode != 0:
            sys.exit(f"the scene failed (rc {p.returncode}):\n{p.stderr[-2000:]}")
        data = json.load(open(rec.name))
    comp = data["compiles"]
    top = [c for c in comp if c["depth"] == 0]
    rows = sorted([c for c in comp if c["depth"] == 0 or c["seconds"] > 1.0], key=lambda c: -c["seconds"])
    compile_s = sum(c["seconds"] for c in top)
    print(f"{a.module} {' '.join(a.scene_args)}: {wall:.1f} s wall in all (cold cache), "
          f"{compile_s:.1f} s in {len(top)} top-level compilations ({len(comp)} with the nested ones)")
    print(table([{"name": c["name"].replace("prism.", ""), "depth": c["depth"], "s": c["seconds"],
                  "passes": ", ".join(f"{k.split('_', 1)[1]} {v:.1f}" for k, v in list(c["passes"].items())[:3])}
                 for c in rows[:25]],
                [("name", "function", "s"), ("depth", "nesting", "d"), ("s", "compile s", ".1f"),
                 ("passes", "slowest passes (s)", "s")]))
    result = {"module": a.module, "scene_args": a.scene_args, "wall_s": wall, "scene_wall_s": data["wall_s"],
              "compile_top_level_s": compile_s, "n_compilations": len(comp), "compilations": comp,
              "numba_inline_copy": os.environ.get("PRISM_NUMBA_INLINE_COPY") or "prism"}
    if a.machine_code:
        result["machine_code"] = data["machine_code"]
        print(f"machine code of {len(data['machine_code'])} compiled PRISM kernels recorded")
    if a.against:
        other = json.load(open(a.against)).get("machine_code") or {}
        differ = sorted(k for k in set(other) | set(data["machine_code"])
                        if other.get(k) != data["machine_code"].get(k))
        result["machine_code_differs_from"] = {"file": a.against, "kernels": differ}
        print(f"against {a.against}: {len(differ)} of {len(set(other) | set(data['machine_code']))} kernels differ"
              + "".join(f"\n  {k[:160]}" for k in differ))
    out = write("compile_time", result, a.json)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
