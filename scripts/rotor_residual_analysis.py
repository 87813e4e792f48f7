"""What the shipped rotor-benchmark residuals learned (agents/rotor_analysis.py), into the docs.

    python scripts/rotor_residual_analysis.py [--episodes 20]

Flies every shipped residual (``quadtrack evaluate --pretrained rotor``: agents/pretrained/rotor/)
on its analysis episodes, fits its x, y, z residual to the disturbance, the position feedback and
the reference's jerk, writes docs/data/rotor_residual_analysis.json and rewrites the block
``rotor-benchmark-learned`` of docs/RESIDUAL_RL.md.
"""

from pathlib import Path

from agents import rotor_report
from agents.evaluate import pretrained_rotor_study
from agents.rotor_analysis import analyse


def run(loaded, episodes):
    spec = loaded[0][1]
    result = analyse([(seed, model, s) for model, s, seed, _ in loaded], spec.env_id, spec.env_kwargs,
                     episodes=episodes)
    result["models"] = [path for *_, path in loaded]
    return result


pretrained_rotor_study(Path(__file__).name, __doc__.split("\n\n")[0], 20, run, rotor_report.LEARNED,
                       rotor_report.learned_markdown)
