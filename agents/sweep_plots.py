"""Learning curves of a sweep: every trial's ``evaluations.csv``, mean and band per configuration.

``quadtrack plot-run DIR`` on a sweep folder (one with ``sweep.json``) draws, for each
configuration, the mean over its training seeds of the evaluation return, the tracking RMSE
and the chattering index during training (the evaluations on the fixed episodes
``100,000 + k``), with a band: the 95 % bootstrap interval of that mean over the seeds
(:func:`agents.stats.bootstrap_ci`, fixed seed), and each seed's curve as a thin line. The
seeds' curves are put on the union of their evaluation steps by linear interpolation
within each run's own range (a run is never extrapolated).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from agents.stats import bootstrap_ci
from agents.sweep import SweepSpec, describe_config, expected_trials
from agents.train import read_evaluations

COLUMNS = (("return_mean", "evaluation return"), ("rmse_mean", "tracking RMSE (tail)"),
           ("chattering_mean", "chattering index"))


def is_sweep_folder(path) -> bool:
    return (Path(path) / "sweep.json").exists()


def sweep_curves(sweep_dir) -> list[dict]:
    """Per configuration: ``{"label", "steps", "runs": {key: (seeds, steps) array}, "mean", "lo", "hi"}``."""
    sweep_dir = Path(sweep_dir)
    spec = SweepSpec.load(sweep_dir)
    groups: dict = {}
    for trial in expected_trials(spec, sweep_dir):
        rows = read_evaluations(sweep_dir / "trials" / trial["name"] / "evaluations.csv")
        if rows:
            groups.setdefault(describe_config(trial["config"]), []).append(rows)
    curves = []
    for label, runs in groups.items():
        steps = np.unique(np.concatenate([[r["steps"] for r in rows] for rows in runs]))
        entry = {"label": label, "steps": steps, "seeds": len(runs), "runs": {}, "mean": {}, "lo": {}, "hi": {}}
        for key, _ in COLUMNS:
            table = np.full((len(runs), steps.size), np.nan)
            for i, rows in enumerate(runs):
                x = np.array([r["steps"] for r in rows])
                y = np.array([r.get(key, np.nan) for r in rows])
                inside = (steps >= x.min()) & (steps <= x.max())
                table[i, inside] = np.interp(steps[inside], x, y)
            entry["runs"][key] = table
            mean = np.full(steps.size, np.nan)
            lo, hi = mean.copy(), mean.copy()
            for j in range(steps.size):
                col = table[:, j][np.isfinite(table[:, j])]
                if col.size:
                    mean[j] = col.mean()
                    lo[j], hi[j] = bootstrap_ci(col)
            entry["mean"][key], entry["lo"][key], entry["hi"][key] = mean, lo, hi
        curves.append(entry)
    if not curves:
        raise ValueError(f"no trial of the sweep in {sweep_dir} has evaluations yet")
    return curves


def plot_sweep_curves(sweep_dir, out, title=None) -> Path:
    """Draw :func:`sweep_curves` into the PNG ``out``; return its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves = sweep_curves(sweep_dir)
    spec = SweepSpec.load(sweep_dir)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2), squeeze=False)
    for c, entry in enumerate(curves):
        color = f"C{c % 10}"
        for k, (key, name) in enumerate(COLUMNS):
            ax = axes[0, k]
            for run in entry["runs"][key]:
                ax.plot(entry["steps"], run, color=color, alpha=0.25, linewidth=0.8)
            seeds = f"mean of {entry['seeds']} seed{'s' if entry['seeds'] != 1 else ''}"
            # (a sweep over seeds alone has one configuration, described as "-": the legend says the seeds)
            ax.plot(entry["steps"], entry["mean"][key], color=color, linewidth=2,
                    label=seeds if entry["label"] == "-" else f"{entry['label']} ({seeds})")
            if entry["seeds"] > 1:
                ax.fill_between(entry["steps"], entry["lo"][key], entry["hi"][key], color=color, alpha=0.2)
            ax.set_xlabel("environment steps")
            ax.set_ylabel(name)
            ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(title or f"sweep {Path(sweep_dir).name}: {spec.algo} on {spec.env_id} "
                          f"(band: 95 % bootstrap interval of the mean over seeds)")
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
