"""Whether simple safety shields keep the shipped rotor residuals from losing episodes
(agents/rotor_shield.py), into the docs.

    python scripts/rotor_shield_study.py [--episodes 1000]

Flies the expert, every shipped residual (``quadtrack evaluate --pretrained rotor``) and each of
its shielded versions (``agents.rotor_shield.SHIELDS``) on the same episodes (seeds from
3,000,000), writes docs/data/rotor_shield_study.json and rewrites the block
``rotor-benchmark-shield`` of docs/RESIDUAL_RL.md.
"""

from pathlib import Path

from agents import rotor_shield
from agents.evaluate import pretrained_rotor_study


def run(loaded, episodes):
    spec = loaded[0][1]
    result = rotor_shield.study([(seed, model, s) for model, s, seed, _ in loaded], spec.env_id, spec.env_kwargs,
                                episodes=episodes)
    result["models"] = [path for *_, path in loaded]
    return result


pretrained_rotor_study(Path(__file__).name, __doc__.split("\n\n")[0], rotor_shield.DEFAULT_EPISODES, run,
                       rotor_shield.DATA, rotor_shield.markdown)
