"""Start-up of the command line: ``slippipe --help`` and every ``slippipe <command> --help`` import none of the
slow science (``slippipe.hzd`` with numba, ``scipy.signal``, ``scipy.integrate``); a command imports them when
it runs the code that needs them.

Each check runs in a fresh interpreter (``sys.executable``), since the test process has imported them long ago.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import slippipe

#: Modules the command line must not import before a command runs the code that needs them.
SLOW = ("slippipe.hzd", "numba", "scipy.signal", "scipy.integrate")

_REPORT = f"""
import sys
print("LOADED:" + ",".join(m for m in {SLOW!r} if m in sys.modules))
"""


def _loaded(code: str, *args: str) -> tuple[list[str], subprocess.CompletedProcess]:
    """Run `code` (then the report of :data:`SLOW`) in a fresh interpreter; the slow modules it left imported."""
    env = dict(os.environ, PYTHONPATH=str(Path(slippipe.__file__).resolve().parents[1]))
    proc = subprocess.run([sys.executable, "-c", code + _REPORT, *args], capture_output=True, text=True, env=env,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("LOADED:")][-1]
    return [m for m in line.removeprefix("LOADED:").split(",") if m], proc


def _hint(loaded, module: str = "slippipe.cli") -> str:
    return (f"imported too early: {', '.join(loaded)}; find the importer in "
            f"`python -X importtime -c \"import {module}\"`")


def test_import_cli_is_light():
    loaded, _ = _loaded("import slippipe.cli")
    assert loaded == [], _hint(loaded)


def test_group_help_is_light():
    # what `python -m slippipe --help` (and the `slippipe` script) runs
    code = ("import runpy, sys\nsys.argv = ['slippipe', '--help']\n"
            "try:\n    runpy.run_module('slippipe', run_name='__main__', alter_sys=True)\n"
            "except SystemExit as exc:\n    assert exc.code in (0, None), exc.code\n")
    loaded, proc = _loaded(code)
    assert "Usage: slippipe" in proc.stdout
    assert loaded == [], _hint(loaded)


def test_every_command_help_is_light():
    code = ("import contextlib, io\nfrom slippipe.cli import cli, main\n"
            "names = sorted(cli.commands)\nassert len(names) >= 9, names\n"
            "for name in names:\n"
            "    buf = io.StringIO()\n"
            "    with contextlib.redirect_stdout(buf):\n"
            "        rc = main([name, '--help'])\n"
            "    assert rc == 0 and 'Usage: slippipe ' + name in buf.getvalue(), (name, rc, buf.getvalue()[:200])\n")
    loaded, _ = _loaded(code)
    assert loaded == [], _hint(loaded)


def test_hzd_defaults_have_one_source():
    # the stage's parameters (what --help and `slippipe config` show) and the analysis's options both take the
    # defaults of slippipe.options.HZD_DEFAULTS
    from slippipe.hzd import AnalysisOptions
    from slippipe.options import HZD_DEFAULTS
    from slippipe.stages.hzd import HzdParams

    assert dataclasses.asdict(AnalysisOptions()) == dict(HZD_DEFAULTS)
    assert dataclasses.asdict(HzdParams()) == dict(HZD_DEFAULTS)


def test_signal_modules_import_scipy_signal_on_use():
    # the filters and the kinematic events import scipy.signal (~0.5 s) when they filter, not when imported
    loaded, _ = _loaded("import slippipe.methods.filtering, slippipe.gait.heading, slippipe.gait.kinematic_events")
    assert "scipy.signal" not in loaded, _hint(loaded, "slippipe.gait.heading")


def test_config_listing_is_light(tmp_path):
    # `slippipe config` checks every default (the cutoff through methods.filtering) and imports no science
    code = ("import contextlib, io, os, sys\nos.chdir(sys.argv[1])\nfrom slippipe.cli import main\nbuf = io.StringIO()\n"
            "with contextlib.redirect_stdout(buf):\n    rc = main(['config'])\n"
            "assert rc == 0 and '[hzd]' in buf.getvalue(), (rc, buf.getvalue()[:200])\n"
            "print('INTERPOLATE:', 'scipy.interpolate' in sys.modules)\n")
    loaded, proc = _loaded(code, str(tmp_path))
    assert loaded == [], _hint(loaded)
    assert "INTERPOLATE: False" in proc.stdout, "slippipe config imported scipy.interpolate"
