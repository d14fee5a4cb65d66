"""Write the simulated in-shoe force logs that sit beside the sample trials in raw/.

No real in-shoe 6-axis log is public, so each sample trial gets one synthesized from its own force
plates (tests/generators/shoelog.synthesize_forcelog, which shares no code with the pipeline): the plate
wrench of each clean contact moved into
a shoe sensor that follows the foot markers, a mounting offset, sensor noise, a 500 Hz logger
clock with a known offset and drift, and dropped packets. The truths are written to
raw/forcelog_truth.json so that tests can check that ingest recovers them.

Run from the repository root: ``python tools/make_sample_forcelogs.py`` (deterministic: fixed seeds).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from slippipe.io.c3d import read_trial
from slippipe.io.forcelog import write_forcelog

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from generators.shoelog import synthesize_forcelog  # noqa: E402  (test-input generator, outside the package)
SAMPLES = {
    # c3d path relative to raw/: (offset_s, drift_ppm, seed)
    "sub-btk01/ses-01/motion/sub-btk01_ses-01_task-walk_run-01_tracksys-vicon_motion.c3d": (0.8375, 120.0, 1),
    "sub-btk02/ses-01/motion/sub-btk02_ses-01_task-walk_run-01_tracksys-vicon_motion.c3d": (-1.2310, 75.0, 2),
    "sub-zoo01/ses-01/motion/sub-zoo01_ses-01_task-walk_run-01_tracksys-vicon_motion.c3d": (1.5042, 180.0, 3),
}


def main() -> None:
    truth = {}
    for rel, (offset, drift, seed) in SAMPLES.items():
        c3d = ROOT / "raw" / rel
        trial = read_trial(c3d)
        # short packet losses only: a long dropout inside a stance makes the events stage report a spurious
        # foot off at the gap (NaN read as unloaded; reported in issue 10), which these samples should not show
        syn = synthesize_forcelog(trial, rate_hz=500.0, offset_s=offset, drift_ppm=drift, n_long_gaps=0, seed=seed)
        out = c3d.with_name(c3d.name.replace("tracksys-vicon_motion.c3d", "tracksys-forceshoe_motion.csv"))
        write_forcelog(out, **syn.write_kwargs(), digits=5)
        truth[rel] = {"forcelog": out.name, "offset_s": offset, "drift_ppm": drift, "rate_hz": 500.0, "seed": seed}
        print(f"wrote {out.relative_to(ROOT)} ({out.stat().st_size / 1e3:.0f} kB)")
    (ROOT / "raw" / "forcelog_truth.json").write_text(json.dumps(truth, indent=2) + "\n")


if __name__ == "__main__":
    main()
