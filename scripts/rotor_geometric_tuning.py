"""The rotor benchmark's geometric baseline with gains tuned on training seeds
(agents/rotor_geometric.py), against the shipped residuals on the held-out episodes.

    python scripts/rotor_geometric_tuning.py [--episodes 50]

Writes docs/data/rotor_geometric_tuning.json and rewrites the block ``rotor-benchmark-geometric``
of docs/RESIDUAL_RL.md.
"""

from pathlib import Path

from agents import rotor_geometric
from agents.evaluate import TrainedModel, pretrained_rotor_study


def run(loaded, episodes):
    spec = loaded[0][1]
    models = [TrainedModel(model, s.normalizer(), seed, path) for model, s, seed, path in loaded]
    return rotor_geometric.study(models, spec.env_id, spec.env_kwargs, episodes=episodes)


pretrained_rotor_study(Path(__file__).name, __doc__.split("\n\n")[0], 50, run, rotor_geometric.DATA,
                       rotor_geometric.markdown)
