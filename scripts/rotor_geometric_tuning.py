"""The rotor benchmark's geometric baseline with gains tuned on training seeds
(agents/rotor_geometric.py), against the shipped residuals on the held-out episodes.

    python scripts/rotor_geometric_tuning.py [--episodes 50]

Writes docs/data/rotor_geometric_tuning.json and rewrites the block ``rotor-benchmark-geometric``
of docs/RESIDUAL_RL.md.
"""

import argparse
import json
import shlex
import sys

import torch

from agents import rotor_geometric
from agents.evaluate import TrainedModel, load_pretrained_rotor
from quad_env import docblocks

parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
parser.add_argument("--episodes", type=int, default=50)
args = parser.parse_args()
if args.episodes < 2:
    parser.error("--episodes must be at least 2")  # (exit status 2)
torch.set_num_threads(1)
loaded = load_pretrained_rotor()
spec = loaded[0][1]
models = [TrainedModel(model, s.normalizer(), seed, path) for model, s, seed, path in loaded]
result = rotor_geometric.study(models, spec.env_id, spec.env_kwargs, episodes=args.episodes)
result["command"] = " ".join(["python scripts/rotor_geometric_tuning.py"] + [shlex.quote(a) for a in sys.argv[1:]])
rotor_geometric.DATA.write_text(json.dumps(result, indent=1) + "\n")
print(rotor_geometric.markdown())
print("rewrote:", ", ".join(docblocks.update_all()) or "nothing (up to date)")
