"""Trial identity and output paths (BIDS-style names where present).

A name such as ``sub-01_ses-01_task-walk_run-03_tracksys-vicon_motion.c3d``
has the entities sub, ses, task, run (and acquisition-level ones such as
tracksys, which do not belong to the trial's identity). Without entities the
file stem is the identity. :func:`unique_trial_ids` makes identities unique
across a batch by adding the parent folder names where two files share one.
"""

from __future__ import annotations

import hashlib
import re
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

__all__ = ["TrialPath", "parse_trial_path", "unique_trial_ids", "output_path", "C3D_SUFFIXES", "find_c3d_files",
           "write_dataset_description"]

C3D_SUFFIXES = (".c3d", ".c3d.zip")
_ENTITY = re.compile(r"(?P<key>[a-zA-Z]+)-(?P<value>[a-zA-Z0-9]+)")
_IDENTITY_KEYS = ("sub", "ses", "task", "acq", "run")


@dataclass(frozen=True)
class TrialPath:
    """Identity of one trial.

    Attributes
    ----------
    trial_id : str
        ``sub-01_ses-01_task-walk_run-03`` or the file stem.
    entities : dict
        BIDS entities found (``{"sub": "01", ...}``).
    source : Path
        The raw file.
    """

    trial_id: str
    entities: dict
    source: Path

    @property
    def subject(self) -> str:
        """BIDS subject label, or empty."""
        return self.entities.get("sub", "")

    @property
    def session(self) -> str:
        """BIDS session label, or empty."""
        return self.entities.get("ses", "")


def parse_trial_path(path: str | Path) -> TrialPath:
    """Trial identity from a file name.

    Parameters
    ----------
    path : str or Path
        A raw trial file.

    Returns
    -------
    TrialPath
    """
    path = Path(path)
    stem = path.name
    for suffix in (".c3d.zip", ".c3d", ".csv", ".h5"):
        if stem.lower().endswith(suffix):
            stem = stem[: -len(suffix)]
            break
    else:
        stem = path.stem
    parts = stem.split("_")
    entities = {}
    for part in parts:
        m = _ENTITY.fullmatch(part)
        if m:
            entities[m["key"]] = m["value"]
    if "sub" in entities:
        trial_id = "_".join(f"{k}-{entities[k]}" for k in _IDENTITY_KEYS if k in entities)
    else:
        trial_id = re.sub(r"[^A-Za-z0-9_.+-]", "_", stem)
    return TrialPath(trial_id, entities, path)


def unique_trial_ids(paths: list[Path]) -> list[TrialPath]:
    """Identities for a batch, made unique with parent folder names where needed.

    Parameters
    ----------
    paths : list of Path
        Raw trial files.

    Returns
    -------
    list of TrialPath
        Same order as ``paths``.
    """
    tps = [parse_trial_path(p) for p in paths]
    depth = 0
    while True:
        counts = Counter(tp.trial_id for tp in tps)
        dup = {k for k, n in counts.items() if n > 1}
        if not dup:
            return tps
        depth += 1
        new = []
        for tp, p in zip(tps, paths):
            if tp.trial_id in dup:
                parents = [q.name for q in Path(p).resolve().parents][:depth][::-1]
                base = parse_trial_path(p).trial_id
                tid = "_".join([re.sub(r"[^A-Za-z0-9.+-]", "_", x) for x in parents] + [base])
                if depth > 8:
                    digest = hashlib.sha256(str(Path(p).resolve()).encode()).hexdigest()[:8]
                    tid = f"{tid}_{digest}"
                new.append(TrialPath(tid, tp.entities, tp.source))
            else:
                new.append(tp)
        tps = new


def output_path(out_dir: Path, tp: TrialPath) -> Path:
    """HDF5 path of a trial: ``sub-XX/[ses-YY/]<id>_desc-slippipe_trial.h5`` or ``<id>_desc-slippipe_trial.h5``."""
    out_dir = Path(out_dir)
    sub = out_dir
    if tp.subject:
        sub = sub / f"sub-{tp.subject}"
        if tp.session:
            sub = sub / f"ses-{tp.session}"
    return sub / f"{tp.trial_id}_desc-slippipe_trial.h5"


def find_c3d_files(inputs: list[Path], *, report_dirs: bool = False):
    """C3D files named or found (recursively) in folders, sorted, without duplicates.

    Parameters
    ----------
    inputs : list of Path
        Files or folders.
    report_dirs : bool, default False
        Also return the folders whose name looks like a C3D file (``x.c3d/``),
        which are not read.

    Returns
    -------
    list of Path, or (list of Path, list of Path) with `report_dirs`
    """
    found: list[Path] = []
    odd_dirs: list[Path] = []
    for p in inputs:
        p = Path(p)
        if p.is_dir():
            if p.name.lower().endswith(C3D_SUFFIXES):
                odd_dirs.append(p)
            for q in sorted(p.rglob("*")):
                if q.name.lower().endswith(C3D_SUFFIXES):
                    if q.is_file():
                        found.append(q)
                    elif q.is_dir():
                        odd_dirs.append(q)
        else:
            found.append(p)
    seen = set()
    out = []
    for q in found:
        key = q.resolve()
        if key not in seen:
            seen.add(key)
            out.append(q)
    return (out, odd_dirs) if report_dirs else out


def write_dataset_description(out_dir: Path, *, version: str) -> Path | None:
    """Write ``dataset_description.json`` (BIDS derivative) into an output folder once.

    Parameters
    ----------
    out_dir : Path
        The ``processed/`` folder; nothing is written when it does not exist.
    version : str
        slippipe's version, for ``GeneratedBy``.

    Returns
    -------
    Path or None
        The file, or None when it existed already or could not be written.
    """
    import json

    desc = Path(out_dir) / "dataset_description.json"
    if desc.exists() or not Path(out_dir).is_dir():
        return None
    body = {"Name": "slippipe derivatives", "BIDSVersion": "1.9.0", "DatasetType": "derivative",
            "GeneratedBy": [{"Name": "slippipe", "Version": version}]}
    tmp = desc.with_suffix(".json.tmp")
    try:
        tmp.write_text(json.dumps(body, indent=2) + "\n")
        tmp.replace(desc)
    except OSError:
        tmp.unlink(missing_ok=True)
        return None
    return desc
