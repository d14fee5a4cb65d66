"""Golden regression: ingest of the bundled sample trials against reviewed summaries.

The summaries in ``tests/golden/`` change only through ``python -m tests.regen_golden`` with the
diff reviewed. Tolerances, per quantity:

* raw data (points, plates): 1e-9 relative — a pure function of the file's bytes;
* derived data (kinematics, kinetics, sync, forces): 1e-6 relative and 1e-9 absolute — the same
  code and inputs; only floating-point reassociation across numpy/scipy builds may differ;
* shapes, NaN counts and text (labels, event kinds, sides) exactly;
* attributes (circle fits, sync offset and quality, stage parameters, root attributes): numbers
  with the tolerance of their group, text and keys exactly.
"""

from __future__ import annotations

import json
import math

import pytest

from tests.regen_golden import GOLDEN, ingest_samples, summarize_file

GOLDEN_FILES = sorted(GOLDEN.glob("*.json"))


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    return ingest_samples(tmp_path_factory.mktemp("golden"))


def test_every_sample_has_a_golden_file(fresh):
    assert sorted(fresh) == sorted(p.stem for p in GOLDEN_FILES)


@pytest.mark.parametrize("golden", GOLDEN_FILES, ids=[p.stem for p in GOLDEN_FILES])
def test_matches_golden(golden, fresh):
    want = json.loads(golden.read_text())
    got = summarize_file(fresh[golden.stem])
    assert sorted(got) == sorted(want), "datasets added or removed: regenerate and review"
    for key, w in want.items():
        g = got[key]
        rel = 1e-9 if key.startswith("raw") else 1e-6
        if key.endswith("@attrs"):
            _same(g, w, key, rel)
            continue
        assert g["shape"] == w["shape"], key
        if w.get("kind") == "text":
            assert g["values"] == w["values"], key
            continue
        assert g["nan"] == w["nan"], key
        for stat in ("first", "last", "mean", "min", "max"):
            if stat in w:
                assert math.isclose(g[stat], w[stat], rel_tol=rel, abs_tol=1e-9), f"{key} {stat}: {g[stat]} != {w[stat]}"


def _same(got, want, where, rel):
    """Attribute values equal: numbers within `rel`, everything else exactly, recursively."""
    if isinstance(want, dict):
        assert isinstance(got, dict) and sorted(got) == sorted(want), f"{where}: keys {sorted(got)} != {sorted(want)}"
        for k in want:
            _same(got[k], want[k], f"{where}.{k}", rel)
    elif isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), f"{where}: {got} != {want}"
        for i, (a, b) in enumerate(zip(got, want)):
            _same(a, b, f"{where}[{i}]", rel)
    elif isinstance(want, float) and isinstance(got, (int, float)) and not isinstance(got, bool):
        if math.isnan(want):
            assert math.isnan(got), f"{where}: {got} != nan"
        else:
            assert math.isclose(got, want, rel_tol=rel, abs_tol=1e-9), f"{where}: {got} != {want}"
    else:
        assert got == want, f"{where}: {got!r} != {want!r}"
