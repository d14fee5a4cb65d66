"""The map through the double stance computes each closed-loop double stance only where its answer needs it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from slippipe.hzd import double_stance as D

from .test_hzd_double_stance import TRUTH, _steps


class _EagerGrid:
    """The grid as it was before the lazy one: every point computed at once, in order."""

    def __init__(self, get, n):
        self._v = [get(k) for k in range(n)]

    def __len__(self):
        return len(self._v)

    def __getitem__(self, k):
        return self._v[k]

    def __iter__(self):
        return iter(self._v)


@pytest.fixture(scope="module")
def walk():
    if not TRUTH.exists():
        pytest.skip("the simulated walk is not in raw/")
    p, steps = _steps()
    ds, g, *_ = steps[0]
    return p, ds, g


def _counted(monkeypatch, p, ds, g, **kw):
    """The map and the pre-impact xi2- of every closed-loop double stance it ran."""
    seen = []
    real = D.double_stance_step

    def counting(q9, qd9, *a, **k):
        seen.append(float(qd9[0]))
        return real(q9, qd9, *a, **k)

    monkeypatch.setattr(D, "double_stance_step", counting)
    per = D.poincare_map_ds(g, ds, p, mu=0.8, n_bisect=4, **kw)
    monkeypatch.setattr(D, "double_stance_step", real)
    return per, seen


def _fields(per, skip=()):
    out = {}
    for f in dataclasses.fields(per):
        if f.name in skip:
            continue
        v = getattr(per, f.name)
        out[f.name] = v.tobytes() if isinstance(v, np.ndarray) else (v if not isinstance(v, float) else
                                                                      np.float64(v).tobytes())
    return out


def test_lazy_grid_and_no_region_change_no_number(monkeypatch, walk):
    """Against every grid point computed first (the code before): the same result bit for bit, with fewer double
    stances; without the region, the same but the region (NaN) and fewer again. Each xi2- is run once."""
    p, ds, g = walk
    per, seen = _counted(monkeypatch, p, ds, g)
    monkeypatch.setattr(D, "_LazyGrid", _EagerGrid)
    eager, seen_eager = _counted(monkeypatch, p, ds, g)
    monkeypatch.undo()
    assert per.exists and np.isfinite(per.multiplier)
    assert _fields(per) == _fields(eager)
    assert len(set(seen)) == len(seen) and len(set(seen_eager)) == len(seen_eager)
    assert set(seen) <= set(seen_eager)

    bare, seen_bare = _counted(monkeypatch, p, ds, g, region=False)
    skip = ("invariant_region_zeta_min", "invariant_region_zeta_max")
    assert _fields(bare, skip) == _fields(per, skip)
    assert np.isnan(bare.invariant_region_zeta_min) and np.isnan(bare.invariant_region_zeta_max)
    # the region's bisections (4 per end inside the grid) are the double stances saved
    n_ends = int(per.invariant_region_zeta_min > 0) + int(np.isfinite(per.invariant_region_zeta_max))
    assert len(seen) - len(seen_bare) >= 4 * n_ends
    assert set(seen_bare) <= set(seen)


def test_grid_past_the_bracket_is_not_run(monkeypatch, walk):
    """Without the region, grid points above the first bracketing cell's upper end are not computed."""
    p, ds, g = walk
    bare, seen = _counted(monkeypatch, p, ds, g, region=False)
    q9m_dot = g.dq(g.theta_minus)[0]
    from slippipe.hzd.nonslip import NonslipZeroDynamics

    zd = NonslipZeroDynamics(g, p)
    xi2 = np.array(seen) * zd.I_minus / q9m_dot          # the xi2- of each double stance run
    q_e, qd_e = ds.exit_state
    xi2_rec = abs(float(D._m.mass_matrix(D._q9(q_e), p)[0, :7] @ qd_e))
    mags = xi2_rec * np.geomspace(0.4, 2.0, 9)
    upper = mags[np.searchsorted(mags, abs(bare.fixed_point_xi2))]   # the bracketing cell's upper grid point
    assert np.max(np.abs(xi2)) <= upper * (1 + 1e-9) + 1e-3 * abs(bare.fixed_point_xi2)
    assert np.max(np.abs(xi2)) >= upper * (1 - 1e-9)
