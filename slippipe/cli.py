"""Command line: ``slippipe ingest``, ``slippipe info``.

Exit codes: 0 ok; 1 input or data error (a batch: any trial failed);
2 usage error; 70 internal error (a bug: rerun with ``--debug`` and report it).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click
import numpy as np

from . import __version__
from .errors import SlippipeError

EXIT_OK, EXIT_DATA, EXIT_USAGE, EXIT_INTERNAL = 0, 1, 2, 70

_EXIT_HELP = "Exit status: 0 ok, 1 bad input or a trial failed, 2 usage error, 70 internal error."


class _State:
    debug = False
    verbose = 0


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100},
             epilog=_EXIT_HELP)
@click.version_option(__version__, package_name="slippipe")
@click.option("-v", "--verbose", count=True, help="More detail on stderr (-v: problems found per trial).")
@click.option("--debug", is_flag=True, help="Show full tracebacks of internal errors.  [default: off]")
def cli(verbose: int, debug: bool):
    """slippipe: gait and slip recordings to validated bipedal-model science.

    \b
    Typical use:
      slippipe ingest raw/ -o processed/
      slippipe info processed/<trial>_desc-slippipe_trial.h5
    """
    _State.debug = debug
    _State.verbose = verbose


# ------------------------------------------------------------------------------------------------
# ingest
# ------------------------------------------------------------------------------------------------

@cli.command(epilog=_EXIT_HELP)
@click.argument("paths", nargs=-1, required=True, type=click.Path(exists=True, path_type=Path))
@click.option("-o", "--output", "out_dir", type=click.Path(file_okay=False, path_type=Path),
              default=Path("processed"), show_default=True, help="Folder for the HDF5 trial files.")
@click.option("--force", is_flag=True, help="Replace existing trial files.  [default: keep them, report 'skipped']")
@click.option("-j", "--jobs", type=click.IntRange(1, 64), default=1, show_default=True,
              help="Trials processed in parallel (processes).")
@click.option("--fz-min", "fz_min_n", type=click.FloatRange(min=0.0), default=20.0, show_default=True,
              help="Force-plate COP is NaN where |vertical force| is below this (N).")
@click.option("--markerset", default=None, metavar="NAME|FILE",
              help="Marker set: a built-in name or a JSON/TOML mapping file.  [default: plug-in-gait]")
@click.option("--cutoff", "cutoff_hz", type=click.FloatRange(min=0.0, min_open=True), default=6.0, show_default=True,
              help="Marker low-pass cutoff (Hz), zero-lag Butterworth, order 4, two-pass corrected.")
@click.option("--no-filter", is_flag=True, help="Do not low-pass the markers.  [default: filter]")
@click.option("--max-gap", type=click.IntRange(min=0), default=10, show_default=True,
              help="Longest marker gap filled by cubic spline (frames); longer gaps stay NaN.")
@click.option("--events", "event_source", type=click.Choice(["auto", "force", "kinematic", "c3d"]), default="auto",
              show_default=True, help="Gait events: force where available else kinematic (auto), or one source only.")
@click.option("--event-threshold", "event_threshold_n", type=click.FloatRange(min=0.0, min_open=True), default=20.0,
              show_default=True, help="Vertical force threshold for foot contact (N).")
@click.option("--threshold-bw", type=click.FloatRange(0.0, 1.0, min_open=True), default=0.10, show_default=True,
              help="COP and RCOF are masked below this normal force (fraction of body weight).")
@click.option("--available-cof", type=click.FloatRange(min=0.0, min_open=True), default=None,
              help="Available friction: steps whose early-stance RCOF exceeds it are marked.  [default: none]")
@click.option("--n-boot", type=click.IntRange(min=0), default=200, show_default=True,
              help="Bootstrap replicates for the circle-fit confidence intervals (0: none).")
@click.option("--sync-method", type=click.Choice(["auto", "trigger", "xcorr", "events"]), default="auto",
              show_default=True, help="Shoe-log clock sync: shared trigger, force cross-correlation with the plates, "
                                      "or contact events vs kinematic events; auto picks the best available.")
@click.option("--sync-search", "sync_search_s", type=click.FloatRange(min=0.0, min_open=True), default=2.0,
              show_default=True, help="Half-width of the clock-offset search window (s).")
@click.option("--forcelog-rate", "forcelog_rate_hz", type=click.FloatRange(min=0.0, min_open=True), default=None,
              help="Sampling rate of headerless force logs without a JSON sidecar (Hz).  [default: from the sidecar]")
@click.option("--compress", is_flag=True,
              help="gzip large datasets: about half the size, 3-4x slower writes.  [default: off]")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON on stdout.  [default: table]")
@click.option("--fail-fast", is_flag=True,
              help="Stop at the first failed trial (trials then run one at a time).  [default: go on]")
@click.option("--no-progress", is_flag=True, help="No progress bar on stderr.  [default: bar when stderr is a terminal]")
def ingest(paths, out_dir, force, jobs, fz_min_n, markerset, cutoff_hz, no_filter, max_gap, event_source,
           event_threshold_n, threshold_bw, available_cof, n_boot, sync_method, sync_search_s, forcelog_rate_hz,
           compress, as_json, fail_fast, no_progress):
    """Read C3D trials (and their shoe force logs) and write one HDF5 file per trial.

    PATHS are C3D files (or .c3d.zip) or folders searched recursively. The
    output of a trial named with BIDS entities (sub-01_ses-01_task-walk_run-03_...)
    goes to OUTPUT/sub-01/ses-01/; other trials go to OUTPUT/ named after the
    file stem (made unique with folder names when two files share a stem).
    A shoe force log named <trial>_forcelog.csv (or ..._tracksys-forceshoe_motion.csv)
    beside a C3D file is read, synchronized to the motion-capture clock and
    stored with the trial (docs/forcelog.md). Input files are only read.

    \b
    Examples:
      slippipe ingest raw/
      slippipe ingest ../shared/data/public -o /tmp/out --jobs 2 --json
    """
    from .io.paths import find_c3d_files
    from .runner import IngestOptions, ingest_batch

    files = find_c3d_files(list(paths))
    if not files:
        raise SlippipeError(f"no C3D files found in {', '.join(str(p) for p in paths)}. "
                            "Pass .c3d files or folders holding them.")
    out_dir = Path(out_dir)
    options = IngestOptions(fz_min_n=fz_min_n, force=force, compress=compress, debug=_State.debug,
                            markerset=markerset, cutoff_hz=None if no_filter else cutoff_hz, max_gap=max_gap,
                            event_source=event_source, event_threshold_n=event_threshold_n,
                            threshold_bw=threshold_bw, available_cof=available_cof, n_boot=n_boot,
                            sync_method=sync_method, sync_search_s=sync_search_s,
                            forcelog_rate_hz=forcelog_rate_hz)
    results = []

    def run(on_result):
        return ingest_batch(files, out_dir, options=options, jobs=jobs, on_result=on_result, fail_fast=fail_fast)

    if no_progress:
        all_results = run(results.append)
    else:
        with click.progressbar(length=len(files), label=f"ingest {len(files)} trial(s)", file=sys.stderr,
                               show_pos=True, item_show_func=lambda r: r.trial_id if r else None) as bar:
            def on_result(r):
                results.append(r)
                bar.update(1, r)

            all_results = run(on_result)
    _write_dataset_description(out_dir)
    _report_ingest(all_results, as_json)
    if any(r.internal for r in all_results):
        for r in all_results:
            if r.internal and _State.debug:
                click.echo(r.traceback, err=True)
        raise SystemExit(EXIT_INTERNAL if all(r.internal for r in all_results if r.status == "failed") else EXIT_DATA)
    if any(r.status == "failed" for r in all_results):
        raise SystemExit(EXIT_DATA)


def _write_dataset_description(out_dir: Path):
    desc = out_dir / "dataset_description.json"
    if desc.exists() or not out_dir.exists():
        return
    body = {"Name": "slippipe derivatives", "BIDSVersion": "1.9.0", "DatasetType": "derivative",
            "GeneratedBy": [{"Name": "slippipe", "Version": __version__}]}
    tmp = desc.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(body, indent=2) + "\n")
    tmp.replace(desc)


def _report_ingest(results, as_json: bool):
    n_ok = sum(r.status == "ok" for r in results)
    n_failed = sum(r.status == "failed" for r in results)
    n_skipped = sum(r.status == "skipped" for r in results)
    if as_json:
        click.echo(json.dumps({"n_ok": n_ok, "n_failed": n_failed, "n_skipped": n_skipped,
                               "trials": [r.to_dict() for r in results]}, indent=2))
    else:
        width = max([len(r.trial_id) for r in results] + [5])
        click.echo(f"{'trial':<{width}}  {'status':<7}  {'frames':>6}  {'Hz':>6}  {'mark':>4}  {'fp':>2}  note")
        for r in results:
            if r.status == "ok":
                parts = []
                if "kinematics" in r.stages:
                    parts.append(f"{r.n_steps} steps")
                else:
                    parts.append("no kinematics")
                if r.n_plates == 0:
                    parts.append("no force plates")
                if r.sync:
                    parts.append(f"shoe log: {r.sync}")
                note = ", ".join(parts)
                if _State.verbose and r.problems:
                    note = "; ".join(r.problems)
                click.echo(f"{r.trial_id:<{width}}  {'ok':<7}  {r.n_frames:>6}  {r.rate_hz:>6.1f}  {r.n_markers:>4}  "
                           f"{r.n_plates:>2}  {note}")
            else:
                click.echo(f"{r.trial_id:<{width}}  {r.status:<7}  {'':>6}  {'':>6}  {'':>4}  {'':>2}  {r.error}")
        click.echo(f"{n_ok} ok, {n_failed} failed, {n_skipped} skipped")
    for r in results:
        if r.status == "failed":
            click.echo(f"Error: {r.error}", err=True)


# ------------------------------------------------------------------------------------------------
# info
# ------------------------------------------------------------------------------------------------

@cli.command(epilog=_EXIT_HELP)
@click.argument("file", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print JSON on stdout.  [default: text]")
@click.option("--all-labels", is_flag=True, help="List every marker and analog label.  [default: first 20]")
def info(file, as_json, all_labels):
    """Describe a C3D file or a slippipe HDF5 trial file.

    Shows rates, frame count, duration, marker and analog labels, force
    plates, events, subject data and the problems found while reading.

    \b
    Examples:
      slippipe info raw/walk.c3d
      slippipe info processed/walk_desc-slippipe_trial.h5 --json
    """
    from .info import describe

    d = describe(file)
    if as_json:
        click.echo(json.dumps(d, indent=2, default=_json_default))
        return
    from .info import format_description

    click.echo(format_description(d, all_labels=all_labels))


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    return str(o)


# ------------------------------------------------------------------------------------------------

def main(argv=None):
    """Entry point: run the CLI, turning errors into one line and an exit status."""
    try:
        rv = cli.main(args=argv, prog_name="slippipe", standalone_mode=False)
    except click.exceptions.Abort:
        click.echo("Aborted.", err=True)
        return 1
    except click.UsageError as exc:
        exc.show()
        return EXIT_USAGE
    except click.ClickException as exc:
        exc.show()
        return exc.exit_code
    except SlippipeError as exc:
        if _State.debug:
            raise
        click.echo(f"Error: {exc}", err=True)
        return EXIT_DATA
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else 0
    except Exception as exc:  # noqa: BLE001
        if _State.debug:
            raise
        click.echo(f"Error: internal error ({type(exc).__name__}: {exc}); rerun with --debug", err=True)
        return EXIT_INTERNAL
    return rv if isinstance(rv, int) else 0


if __name__ == "__main__":
    sys.exit(main())
