"""One progress display for a run or a whole scene, however many ``Simulation.run`` calls it takes.

>>> p = Progress(t_end=0.05, label="collision")        # doctest: +SKIP
>>> while ...: sim.run(n_steps=k, progress=p)            # doctest: +SKIP
>>> p.close(sim)                                          # doctest: +SKIP

It shows the percent of the simulated time to ``t_end``, steps/s, the ETA and the energy balance;
on a terminal one line updated in place (every ``TTY_EVERY`` s), elsewhere (a log, a pipe) one line
every ``LOG_EVERY`` s; only :meth:`close` prints 100 %.
"""
from __future__ import annotations

import sys
import time

__all__ = ["Progress", "TTY_EVERY", "LOG_EVERY"]

TTY_EVERY = 0.5     #: seconds between updates of the line on a terminal
LOG_EVERY = 10.0    #: seconds between lines in a log


class Progress:
    """Progress of a simulation towards the simulated time ``t_end`` [s], written to ``stream``
    (default stderr). ``every``: seconds between updates (default: TTY_EVERY on a terminal, else
    LOG_EVERY); ``on_start``: called once, at the first update (when the first piece has run, e.g.
    to say that the kernels finished compiling); ``clock``: the wall clock (for tests)."""

    def __init__(self, t_end: float, label: str = "", stream=None, every: float | None = None,
                 on_start=None, clock=time.perf_counter):
        self.t_end = float(t_end)
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        isatty = getattr(self.stream, "isatty", None)
        self.tty = bool(isatty and isatty())
        self.every = (TTY_EVERY if self.tty else LOG_EVERY) if every is None else float(every)
        self.clock = clock
        self.on_start = on_start
        self.wall0 = clock()
        self.last = self.wall0
        self.start = None           # (simulated time, step) at the first update
        self.lines = 0
        self.closed = False

    def _line(self, sim, fraction: float) -> str:
        s = sim.state
        wall = max(self.clock() - self.wall0, 1e-12)
        rate = (s.step - self.start[1]) / wall
        eta = wall * (1.0 - fraction) / fraction if fraction > 0 else float("inf")
        head = f"  {self.label}  " if self.label else "  "
        return (f"{head}t = {s.time:.6g} s  {100.0 * fraction:5.1f} %  {rate:,.0f} steps/s  ETA {eta:.0f} s  "
                f"energy balance {sim.energies()['balance']:.3e} J")

    def _write(self, text: str, final: bool) -> None:
        if self.tty:
            self.stream.write("\r" + text + ("\n" if final else "\x1b[K"))
        else:
            self.stream.write(text + "\n")
        self.stream.flush()
        self.lines += 1

    def update(self, sim) -> None:
        """Called after each piece of the run: writes a line when ``every`` seconds have passed."""
        if self.closed:
            return
        if self.start is None:
            self.start = (sim.state.time, sim.state.step)
            if self.on_start is not None:
                self.on_start()
        now = self.clock()
        if now - self.last < self.every:
            return
        self.last = now
        span = self.t_end - self.start[0]
        fraction = 1.0 if span <= 0 else (sim.state.time - self.start[0]) / span
        self._write(self._line(sim, min(max(fraction, 0.0), 0.999)), final=False)

    def close(self, sim) -> None:
        """The final line (100 %, with the wall time); later calls do nothing."""
        if self.closed:
            return
        if self.start is None:
            self.start = (sim.state.time, sim.state.step)
        self.closed = True
        self._write(self._line(sim, 1.0).replace("ETA 0 s", f"done in {self.clock() - self.wall0:.1f} s"),
                    final=True)
