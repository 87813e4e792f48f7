"""The paper's experiments (Section V): scenarios as data, runs, figures, verdicts, report.

``quadtrack reproduce`` runs :func:`reproduce`; the pieces are usable on their own:

* :mod:`~quad_env.experiments.settings`: :class:`ReproduceSettings` (full and quick);
* :mod:`~quad_env.experiments.scenarios`: :class:`Scenario`, :class:`Experiment` and one
  function per figure of the paper;
* :mod:`~quad_env.experiments.runner`: batched, cached runs and their summaries;
* :mod:`~quad_env.experiments.sampling`: where the sampled loop departs from the
  continuous-time theorems, and the adaptive control period that restores them;
* :mod:`~quad_env.experiments.figures`: the figure makers;
* :mod:`~quad_env.experiments.claims`: the verdict on every claim of Section V;
* :mod:`~quad_env.experiments.report`: ``docs/RESULTS.md``.
"""

from quad_env.experiments.scenarios import Experiment, Scenario, fig7_initial_state, paper_experiments
from quad_env.experiments.settings import ReproduceSettings


def reproduce(settings, out_dir, report_path, progress=None):
    """Run every experiment, write the figures and the report (see :mod:`.reproduction`)."""
    from quad_env.experiments.reproduction import reproduce as _reproduce

    return _reproduce(settings, out_dir, report_path, progress)


__all__ = ["Experiment", "ReproduceSettings", "Scenario", "fig7_initial_state", "paper_experiments", "reproduce"]
