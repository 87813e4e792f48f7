"""How often the shipped rotor residuals lose an episode against the expert, on many held-out
episodes (agents/rotor_divergence.py), into the docs.

    python scripts/rotor_divergence_study.py [--episodes 1000]

Flies the expert and every shipped residual (``quadtrack evaluate --pretrained rotor``) on the
same held-out episodes (seeds from 1,000,050), writes docs/data/rotor_divergence_study.json and
rewrites the block ``rotor-benchmark-divergence`` of docs/RESIDUAL_RL.md.
"""

from pathlib import Path

from agents import rotor_divergence
from agents.evaluate import pretrained_rotor_study


def run(loaded, episodes):
    spec = loaded[0][1]
    result = rotor_divergence.study([(seed, model, s) for model, s, seed, _ in loaded], spec.env_id,
                                    spec.env_kwargs, episodes=episodes)
    result["models"] = [path for *_, path in loaded]
    return result


pretrained_rotor_study(Path(__file__).name, __doc__.split("\n\n")[0], rotor_divergence.DEFAULT_EPISODES, run,
                       rotor_divergence.DATA, rotor_divergence.markdown)
