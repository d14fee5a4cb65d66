"""``slippipe config`` and ``slippipe info``: the effective configuration, and what a file holds."""

from __future__ import annotations

import json
from pathlib import Path

import click

from .common import _EXIT_HELP, _json_default, _load_config, cli
from .parameters import _option_name, _params_class, _strip_label, stage_options


@cli.command(epilog=_EXIT_HELP)
@click.argument("paths", nargs=-1, type=click.Path(exists=True, path_type=Path))
@click.option("--show", is_flag=True, help="Print the effective configuration with the source of each value "
              "(what the command does with or without this flag; kept for scripts).")
@click.option("--config", "config_file", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None,
              help="Lab configuration file (TOML).  [default: slippipe.toml of the dataset of PATHS, if any]")
@stage_options(("ingest", "kinematics", "sync", "events", "subject", "kinetics", "validate", "hzd", "export",
                "summary"))
def config(paths, show, config_file, **stage_kwargs):
    """Show the effective per-stage configuration: defaults, slippipe.toml, options.

    Each value is printed as TOML with where it came from (default, file or
    option). The output is itself a valid slippipe.toml.

    \b
    Examples:
      slippipe config --show raw/
      slippipe config --show --config lab.toml --cutoff 8
    """
    from .. import config as config_mod
    from ..stages import stage_names

    names = ["ingest"] + [n for n in ("kinematics", "sync", "events", "subject", "kinetics", "validate", "hzd")
                          if n in stage_names()] + ["export", "summary"]
    file_values, file_path = _load_config(list(paths) or [Path.cwd()], config_file)
    cli_values: dict = {}
    for name in names:
        for f in _params_class(name).fields_info():
            key = f"{name}__{f.name}"
            v = stage_kwargs.pop(key, None)
            off = stage_kwargs.pop(f"{key}__off", None)
            if off:
                cli_values.setdefault(name, {})[f.name] = None
            elif v is not None:
                cli_values.setdefault(name, {})[f.name] = tuple(v) if isinstance(v, (list, tuple)) else v
    from ..errors import ParameterError

    for name, vals in cli_values.items():   # a bad option value is a usage error naming the option (exit 2)
        fields = {f.name: f for f in _params_class(name).fields_info()}
        for k, v in vals.items():
            try:
                _params_class(name).from_mapping({k: v})
            except ParameterError as exc:
                raise click.UsageError(f"{_option_name(fields[k])} {v!r}: {_strip_label(str(exc))}") from None
    resolved = config_mod.resolve_all(names, file_values=file_values, cli_values=cli_values, file_path=file_path)
    click.echo(config_mod.format_config(resolved))


@cli.command(epilog=_EXIT_HELP)
@click.argument("file", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print JSON on stdout.  [default: text]")
@click.option("--all-labels", is_flag=True, help="List every marker and analog label.  [default: first 20]")
def info(file, as_json, all_labels):
    """Describe a C3D file or a slippipe HDF5 trial file.

    Shows rates, frame count, duration, marker and analog labels, force
    plates, events, subject data, the stages and whether any is stale, and
    the problems found while reading.

    \b
    Examples:
      slippipe info raw/walk.c3d
      slippipe info processed/walk_desc-slippipe_trial.h5 --json
    """
    from ..info import describe, format_description

    d = describe(file)
    if as_json:
        click.echo(json.dumps(d, indent=2, default=_json_default))
        return
    click.echo(format_description(d, all_labels=all_labels))
