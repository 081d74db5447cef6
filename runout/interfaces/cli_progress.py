"""Progress of `runout run`/`study`/`submit --wait` on stderr: a bar on a terminal, lines in a log.

On a terminal the bar is tqdm's (it sizes itself to the window, redraws one line and
clears it at the end); anywhere else (a pipe, a file, CI) each update is a whole line with
no carriage return: one when a phase starts, then at most one every `interval_s` of wall
time, and one at the end. Settling is its own phase: its time counts from the fill and is
shown against run.settling.max_time_s (the latest release), never against the collapse's
run.end_time_s; the collapse counts from the release and is shown against run.end_time_s.
"""

from __future__ import annotations

import sys
import time

# Lines in a log: at most one per this many seconds within a phase.
LOG_INTERVAL_S = 5.0


def is_terminal(stream) -> bool:
    isatty = getattr(stream, "isatty", None)
    try:
        return bool(isatty and isatty())
    except ValueError:  # a closed stream
        return False


def _eta(eta_s: float | None) -> str:
    return "?" if eta_s is None else f"{eta_s:.1f} s"


def describe(p, settling_max_s: float | None) -> str:
    """`settling t=0.212 s (max 1 s)` or `collapse t=0.150/0.3 s`: where the run is, by phase."""
    if p.phase == "settling":
        limit = f" (max {settling_max_s:g} s)" if settling_max_s is not None else ""
        return f"settling t={p.simulated_time_s:.3f} s{limit}"
    return f"{p.phase} t={p.simulated_time_s:.3f}/{p.end_time_s:g} s"


class LineProgress:
    """Whole lines, no `\\r`: one per phase start, then at most every interval_s, and the end."""

    def __init__(self, stream=None, settling_max_s: float | None = None, interval_s: float = LOG_INTERVAL_S,
                 clock=time.monotonic):
        self.stream = stream if stream is not None else sys.stderr
        self.settling_max_s = settling_max_s
        self.interval_s = interval_s
        self.clock = clock
        self._phase: str | None = None
        self._seen: set[str] = set()
        self._last = float("-inf")
        self._ended = False

    def __call__(self, p) -> None:
        if self._ended:
            return
        now = self.clock()
        end = p.fraction >= 1.0
        new_phase = p.phase != self._phase and p.phase not in self._seen
        if not (end or new_phase or now - self._last >= self.interval_s):
            return
        self._phase, self._last = p.phase, now
        self._seen.add(p.phase)
        if end:
            self._ended = True
            line = (f"done: t={p.simulated_time_s:.3f} s after release, {p.steps} steps "
                    f"in {p.wall_time_s:.1f} s of stepping")
        else:
            rate = p.steps / p.wall_time_s if p.wall_time_s > 0 else 0.0
            line = (f"{describe(p, self.settling_max_s)}  {100 * p.fraction:.1f}%  "
                    f"{rate:.3g} steps/s  ETA {_eta(p.eta_s)}")
        self.stream.write(f"runout: {line}\n")
        self.stream.flush()

    def close(self) -> None:
        pass


class BarProgress:
    """tqdm's bar over the whole request (all runs, settling and collapse), the phase as its label;
    made at the first update, cleared at the end."""

    def __init__(self, stream=None, settling_max_s: float | None = None):
        self.stream = stream if stream is not None else sys.stderr
        self.settling_max_s = settling_max_s
        self.bar = None

    def __call__(self, p) -> None:
        if self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(total=1000, file=self.stream, leave=False, dynamic_ncols=True,
                            desc=describe(p, self.settling_max_s),
                            bar_format="{desc} {bar} {percentage:5.1f}%{postfix}")
        rate = p.steps / p.wall_time_s if p.wall_time_s > 0 else 0.0
        self.bar.set_description_str(describe(p, self.settling_max_s), refresh=False)
        self.bar.set_postfix_str(f"{rate:.3g} steps/s  ETA {_eta(p.eta_s)}", refresh=False)
        self.bar.update(max(0, round(1000 * p.fraction) - self.bar.n))
        if p.fraction >= 1.0:
            self.close()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def make_progress(quiet: bool = False, settling_max_s: float | None = None, stream=None):
    """The progress callback for a local run: None when quiet, else a bar or lines."""
    if quiet:
        return None
    stream = stream if stream is not None else sys.stderr
    if is_terminal(stream):
        return BarProgress(stream, settling_max_s)
    return LineProgress(stream, settling_max_s)


class JobProgress:
    """`runout submit --wait`: the job resource's state and progress, lines unless on a terminal."""

    def __init__(self, stream=None, interval_s: float = LOG_INTERVAL_S, clock=time.monotonic):
        self.stream = stream if stream is not None else sys.stderr
        self.terminal = is_terminal(self.stream)
        self.interval_s = interval_s
        self.clock = clock
        self._state: str | None = None
        self._last = float("-inf")
        self._bar = None

    def __call__(self, job: dict) -> None:
        p = job.get("progress") or {}
        fraction = float(p.get("fraction") or 0.0)
        text = f"{job.get('state', '?')} {100 * fraction:5.1f}%  ETA {_eta(p.get('eta_s'))}"
        if self.terminal:
            if self._bar is None:
                from tqdm import tqdm

                self._bar = tqdm(total=1000, file=self.stream, leave=False, dynamic_ncols=True,
                                 bar_format="{desc} {bar} {percentage:5.1f}%")
            self._bar.set_description_str(f"{job.get('state', '?')} ETA {_eta(p.get('eta_s'))}", refresh=False)
            self._bar.update(max(0, round(1000 * fraction) - self._bar.n))
            return
        now = self.clock()
        if job.get("state") != self._state or now - self._last >= self.interval_s:
            self._state, self._last = job.get("state"), now
            self.stream.write(f"runout: {text.strip()}\n")
            self.stream.flush()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
