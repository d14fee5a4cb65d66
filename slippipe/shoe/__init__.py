"""In-shoe force logs on the motion-capture clock.

* :mod:`slippipe.shoe.sync` — clock estimation (trigger, plate cross-correlation, gait events) and the
  tests that a log belongs to its trial; ``estimate_sync``, ``SyncResult``, ``find_trigger_edges``;
* :mod:`slippipe.shoe.resample` — anti-aliased resampling through the clock mapping;
* :mod:`slippipe.shoe.cop` — shoe COP on the sole plane, sole plane from foot-flat frames;
* :mod:`slippipe.shoe.feet` — foot and pelvis points from the marker set;
* :mod:`slippipe.shoe.groups` — the ``/forces`` and ``/raw/forcelog`` groups.

Every public name stays importable from :mod:`slippipe.shoe.sync`.
"""
