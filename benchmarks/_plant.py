"""Planted slowdowns for the benchmarks' self-checks, read from ``SLIPPIPE_BENCH_PLANT`` by the harness only.

``writer_sleep`` (or ``writer_sleep:SECONDS``): every trial-file write (``slippipe.io.hdf5._put_all``,
called once per file by ``write_trial_file`` and ``write_groups``) sleeps :data:`SLEEP_S` (or SECONDS)
first. Applied in this process (and
so in ``ingest --jobs 1``); nothing in ``slippipe/`` sleeps or reads the variable.
"""

from __future__ import annotations

import functools
import os
import time

#: Seconds slept per trial-file write by ``writer_sleep``.
SLEEP_S = 1.0


def apply() -> str:
    """Apply the slowdown named by ``SLIPPIPE_BENCH_PLANT`` (empty: none); returns what was planted."""
    name = os.environ.get("SLIPPIPE_BENCH_PLANT", "").strip()
    if not name:
        return ""
    kind, _, arg = name.partition(":")
    if kind != "writer_sleep":
        raise SystemExit(f"SLIPPIPE_BENCH_PLANT={name!r}: unknown; the one planted slowdown is 'writer_sleep'")
    seconds = float(arg) if arg else SLEEP_S
    import slippipe.io.hdf5 as h5

    original = h5._put_all

    @functools.wraps(original)
    def slow(*args, **kwargs):
        time.sleep(seconds)
        return original(*args, **kwargs)

    h5._put_all = slow
    return f"writer_sleep ({seconds:g} s per trial-file write)"
