"""The fuzz oracle: run the CLI in-process on one input and check that it fails only cleanly.

A case passes when ``slippipe.cli.main`` returns 0 or 1 (never 70, an internal error), prints no
traceback, uses at most ``timeout_s`` of CPU time (the machine may be shared: a wall-clock alarm at
four times that catches a process that blocks), its resident memory grows by at most ``max_mb`` (the
peak RSS, reset before the call through ``/proc/self/clear_refs``; tracemalloc where that is not
available), and every trial file it wrote opens and every dataset reads.
"""

from __future__ import annotations

import contextlib
import io
import signal
import time
import tracemalloc
import warnings
from dataclasses import dataclass
from pathlib import Path

import h5py

from slippipe.cli import main

__all__ = ["Outcome", "run_cli", "check_outputs"]


@dataclass
class Outcome:
    """What one CLI call did."""

    code: int
    seconds: float   # CPU time of the call (process time)
    peak_mb: float
    stderr: str
    stdout: str
    timed_out: bool = False

    def problems(self, *, timeout_s: float, max_mb: float) -> list[str]:
        """The oracle's complaints (empty: the case passes)."""
        out = []
        if self.timed_out or self.seconds > timeout_s:
            out.append(f"took {self.seconds:.1f} s of CPU (limit {timeout_s:g} s)"
                       + (" and hit the wall-clock alarm" if self.timed_out else ""))
        if self.code not in (0, 1):
            out.append(f"exit status {self.code}")
        if "Traceback" in self.stderr or "internal error" in self.stderr:
            out.append("traceback / internal error on stderr: " + self.stderr.strip().splitlines()[-1][:300])
        if self.peak_mb > max_mb:
            out.append(f"memory grew by {self.peak_mb:.0f} MB (limit {max_mb:g} MB)")
        return out


class _Timeout(BaseException):
    """Raised by the alarm; a BaseException so that the CLI's ``except Exception`` does not swallow it."""


def _rss_mb(field: str) -> float | None:
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return float(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def _reset_peak_rss() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


def run_cli(args: list[str], *, timeout_s: float = 30.0) -> Outcome:
    """Run ``slippipe.cli.main(args)`` in this process with time limits and a memory probe."""
    def on_alarm(signum, frame):
        raise _Timeout()

    err, out = io.StringIO(), io.StringIO()
    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, 4.0 * timeout_s)
    use_proc = _reset_peak_rss() and _rss_mb("VmHWM") is not None
    rss0 = _rss_mb("VmRSS") if use_proc else 0.0
    if not use_proc:
        tracemalloc.start()
    t0, c0 = time.perf_counter(), time.process_time()
    timed_out = False
    code = -1
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out), warnings.catch_warnings():
            warnings.simplefilter("default")  # as for a user: warnings are printed, not raised
            code = main(list(args))
    except _Timeout:
        timed_out = True
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, old)
        cpu = time.process_time() - c0
        if use_proc:
            peak = (_rss_mb("VmHWM") or 0.0) - (rss0 or 0.0)
        else:
            peak = tracemalloc.get_traced_memory()[1] / 2**20
            tracemalloc.stop()
    del t0
    return Outcome(int(code) if code is not None else 0, cpu, peak, err.getvalue(), out.getvalue(), timed_out)


def check_outputs(folder: Path) -> list[str]:
    """Every ``*.h5`` under ``folder`` opens and every dataset and attribute reads; returns the failures."""
    bad = []
    for p in sorted(Path(folder).rglob("*.h5")):
        try:
            with h5py.File(p, "r") as f:
                def visit(name, obj):
                    dict(obj.attrs)
                    if isinstance(obj, h5py.Dataset):
                        obj[()]
                f.visititems(visit)
                dict(f.attrs)
        except Exception as exc:  # noqa: BLE001  (any failure to read back is a finding)
            bad.append(f"{p.name}: {type(exc).__name__}: {exc}")
    return bad
