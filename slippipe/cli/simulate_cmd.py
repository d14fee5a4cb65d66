"""``slippipe simulate``: a simulated trial with known truth (C3D, shoe log, truth file)."""

from __future__ import annotations

from pathlib import Path

import click

from .common import _EXIT_HELP, cli


@cli.command(epilog=_EXIT_HELP)
@click.argument("scenario", type=click.Choice(["walk", "slip-recovery", "slip-fall", "skating"]))
@click.option("-o", "--output", "out_dir", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Root of a raw BIDS folder; files go to sub-<subject>/ses-01/motion/.")
@click.option("--height", "height_m", type=click.FloatRange(0.5, 2.5), default=1.75, show_default=True,
              help="Body height (m).")
@click.option("--mass", "mass_kg", type=click.FloatRange(10.0, 250.0), default=70.0, show_default=True,
              help="Body mass (kg).")
@click.option("--mu", type=click.FloatRange(min=0.0, min_open=True), default=None,
              help="Friction coefficient of the slippery floor.  [default: 0.03 (slip-recovery), 0.05 (skating), 0.02 (slip-fall)]")
@click.option("--slip-step", type=click.IntRange(2, 8), default=3, show_default=True,
              help="Touchdown (from the first of the simulation) that lands on the slippery patch.")
@click.option("--steps", "n_steps", type=click.IntRange(3, 12), default=6, show_default=True,
              help="Steps to simulate.")
@click.option("--duration", "duration_s", type=click.FloatRange(2.0, 120.0), default=None,
              help="Walk only: capture length (s), overrides --steps; 20 s or more for the clock-drift check.  "
                   "[default: from --steps]")
@click.option("--marker-noise", "marker_noise_m", type=click.FloatRange(min=0.0), default=0.0005,
              show_default=True, help="Standard deviation of white marker noise per axis (m).")
@click.option("--skin-offset", "skin_offset_m", type=click.FloatRange(min=0.0), default=0.002, show_default=True,
              help="Standard deviation of each marker's static offset from its anatomical place (m).")
@click.option("--soft-tissue", "soft_tissue_m", type=click.FloatRange(min=0.0), default=0.0, show_default=True,
              help="Amplitude of soft-tissue artefact on the thigh and shank markers (m); 0: off.")
@click.option("--gaps", "n_gaps", type=click.IntRange(min=0), default=3, show_default=True,
              help="Marker gaps (2-8 frames each) on random non-foot markers.")
@click.option("--force-noise", "force_noise_n", type=click.FloatRange(min=0.0), default=0.5, show_default=True,
              help="Force-plate channel noise (N).")
@click.option("--shoe-noise", "shoe_noise_n", type=click.FloatRange(min=0.0), default=0.8, show_default=True,
              help="In-shoe sensor force noise (N).")
@click.option("--clock-offset", "clock_offset_s", type=float, default=None,
              help="Shoe-logger clock offset (s): t_mocap = (1 + drift) t_log + offset.  [default: random]")
@click.option("--clock-drift", "clock_drift_ppm", type=float, default=None,
              help="Shoe-logger clock drift (ppm).  [default: random in [-60, 60]]")
@click.option("--dropped-packets", type=click.IntRange(min=0), default=6, show_default=True,
              help="Bursts of 1-3 missing logger rows.")
@click.option("--seed", type=int, default=0, show_default=True, help="Random seed; the same seed gives the same files.")
@click.option("--subject", default="sim01", show_default=True, help="BIDS subject label.")
@click.option("--run", type=click.IntRange(min=1), default=1, show_default=True, help="BIDS run index.")
def simulate(scenario, out_dir, **kwargs):
    """Simulate a trial with known truth: a C3D, a shoe force log and a truth file.

    The gait is the closed-loop bipedal model walking (its own controller and
    the model's contact and impact physics), recorded as a lab would: Plug-in
    Gait markers with skin offsets and noise, force plates, two 6-axis shoe
    sensors on their own clock. The truth file holds the model parameters,
    joint trajectories, events, slip and clock offset.

    \b
    Examples:
      slippipe simulate slip-recovery -o raw/ --subject sim03 --mu 0.05 --seed 1
    """
    from ..simulate.scenarios import simulate_trial

    sim = simulate_trial(scenario, out_dir, **kwargs)
    for label in ("c3d", "forcelog", "truth"):
        p = getattr(sim, label, None)
        if p is not None:
            click.echo(f"{label:8s} {p}")
