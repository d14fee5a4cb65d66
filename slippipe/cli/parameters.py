"""Click options generated from the stages' parameters, their values over the configuration file, and the usage
checks made before any trial is read."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import click

from ..errors import SlippipeError


def _field_type(f: dataclasses.Field):
    default = f.default
    ann = str(f.type)
    meta = f.metadata
    if meta.get("choices"):
        return click.Choice([str(c) for c in meta["choices"]])
    if isinstance(default, bool) or ann.startswith("bool"):
        return None
    if "float" in ann and "str" in ann:   # a number or a keyword: the parameters dataclass checks it
        return str
    lo, hi = meta.get("min"), meta.get("max")
    if isinstance(default, int) or ann.startswith("int"):
        return click.IntRange(min=lo, max=hi) if (lo is not None or hi is not None) else int
    if isinstance(default, float) or "float" in ann:
        if lo is not None or hi is not None:
            return click.FloatRange(min=lo, max=hi, min_open=bool(meta.get("min_open")))
        return float
    return str


def _option_name(f: dataclasses.Field) -> str:
    return f.metadata.get("cli") or "--" + f.name.replace("_", "-")


def _params_class(name: str):
    """Parameters class of a configuration table: a stage's, or ``ingest``/``export``'s (ImportError if absent)."""
    from ..params import COMMAND_TABLES
    from ..stages import get_stage

    return COMMAND_TABLES[name] if name in COMMAND_TABLES else get_stage(name).Params


def stage_options(stage_names, *, prefix: bool = False, shown_defaults: dict | None = None,
                  help_texts: dict | None = None):
    """A decorator adding the click options of the named stages' (or command tables') parameters.

    ``shown_defaults`` maps a parameter's field name to the default a command uses in place of the stage's
    (``hzd`` sweeps ``xi2`` where the stage's ``sweep`` is ``none``): its ``--help`` says that one;
    ``help_texts`` maps a field name to the command's own help text of that option.
    """

    def deco(fn):
        for name in reversed(list(stage_names)):
            try:
                params_cls = _params_class(name)
            except ImportError:
                continue
            for f in reversed(params_cls.fields_info()):
                meta = f.metadata
                dest = f"{name}__{f.name}"
                opt = _option_name(f)
                default = f.default
                help_text = (help_texts or {}).get(f.name, meta["help"])
                if meta.get("tristate"):
                    fn = click.option(f"{opt}/{meta['flag']}", dest, default=None,
                                      help=f"{help_text}  [default: neither, detected]")(fn)
                    continue
                if isinstance(default, bool):
                    off = meta.get("flag") or "--no-" + opt[2:]
                    fn = click.option(f"{opt}/{off}", dest, default=None,
                                      help=f"{help_text}  [default: {opt if default else off}]")(fn)
                    continue
                if meta.get("flag") and not meta.get("tristate"):
                    fn = click.option(meta["flag"], f"{dest}__off", is_flag=True,
                                      help=f"Turn off {opt} (stage {name}).")(fn)
                typ = _field_type(f)
                shown = "none" if default is None else (",".join(map(str, default)) if isinstance(default, tuple)
                                                        else str(default))
                shown = (shown_defaults or {}).get(f.name, shown)
                nargs = meta.get("nargs") or 1
                fn = click.option(opt, dest, type=typ, default=None, nargs=nargs, show_default=False,
                                  help=f"{help_text}  [default: {shown}]")(fn)
        return fn

    return deco


def collect_params(stage_names, kwargs: dict, *, config_values: dict | None = None) -> dict:
    """Stage parameters from the CLI keyword arguments (consumed from `kwargs`) over the configuration file.

    A value given on the command line that its parameter refuses is a usage error (exit 2) naming the
    option; a file value that does not fit is an error of the file (exit 1, :mod:`slippipe.config`).
    """
    from ..errors import ParameterError

    out = {}
    config_values = config_values or {}
    for name in stage_names:
        try:
            params_cls = _params_class(name)
        except ImportError:
            continue
        values = dict(config_values.get(name, {}))
        given = {}
        for f in params_cls.fields_info():
            key = f"{name}__{f.name}"
            v = kwargs.pop(key, None)
            off = kwargs.pop(f"{key}__off", None)
            if off:
                given[f.name] = (None if not isinstance(f.default, bool) else False, meta_flag(f))
                continue
            if v is not None:
                given[f.name] = (tuple(v) if isinstance(v, (list, tuple)) else v, _option_name(f))
        for fname, (v, opt) in given.items():   # each option alone: a bad value names its option
            try:
                params_cls.from_mapping({fname: v}, where=opt)
            except ParameterError as exc:
                raise click.UsageError(f"{opt} {v!r}: {_strip_label(str(exc))}") from None
            values[fname] = v
        out[name] = params_cls.from_mapping(values, where=f"[{name}]")
    return out


def meta_flag(f: dataclasses.Field) -> str:
    """The option that turns a parameter off (``--no-filter``)."""
    return f.metadata.get("flag") or "--no-" + _option_name(f)[2:]


def _strip_label(text: str) -> str:
    # "kinematics cutoff_hz: cutoff: expected ..." -> "expected ...": the option is named by the caller
    parts = text.split(": ")
    return parts[-1] if len(parts) > 1 else text


def _check_upfront(stage_params: dict, c3d_files=None) -> None:
    """Usage checks that need no trial: the marker set exists, the cutoff is below every file's Nyquist rate,
    the validate stage's gamma is a number or 'auto'. Raises click.UsageError (exit 2)."""
    kin = stage_params.get("kinematics")
    if kin is not None and kin.markerset is not None:
        spec = str(kin.markerset)
        if Path(spec).suffix.lower() in (".json", ".toml") or "/" in spec or "\\" in spec:
            if not Path(spec).is_file():
                raise click.UsageError(f"--markerset {spec}: no such file. Give a built-in name or a JSON/TOML "
                                       "marker-set file.")
        else:
            from ..gait.markersets import load_markerset

            try:
                load_markerset(spec)
            except SlippipeError:
                from ..io.markersets import builtin_markerset_names

                raise click.UsageError(f"--markerset {spec!r}: no built-in marker set of that name; built-in sets: "
                                       f"{', '.join(builtin_markerset_names())}, or a JSON/TOML marker-set file."
                                       ) from None
    cutoff = getattr(kin, "cutoff_hz", None) if kin is not None else None
    if isinstance(cutoff, float) and c3d_files:
        from ..io.paths import read_c3d_header_rate

        for f in c3d_files:
            rate = read_c3d_header_rate(f)
            if rate is not None and cutoff >= rate / 2:
                raise click.UsageError(f"--cutoff {cutoff:g}: at or above the Nyquist frequency ({rate / 2:g} Hz) of "
                                       f"{f} (markers at {rate:g} Hz). Give a cutoff below {rate / 2:g} Hz, or "
                                       "'residual'.")
    val = stage_params.get("validate")
    if val is not None and hasattr(val, "gamma"):
        from ..validation.measured import parse_gamma

        try:
            parse_gamma(val.gamma)
        except SlippipeError as exc:
            raise click.UsageError(f"--gamma {val.gamma!r}: {_strip_label(str(exc))}") from None
