"""How often the shipped rotor residuals lose an episode against the expert, on many held-out
episodes (agents/rotor_divergence.py), into the docs.

    python scripts/rotor_divergence_study.py [--episodes 1000]

Flies the expert and every shipped residual (``quadtrack evaluate --pretrained rotor``) on the
same held-out episodes (seeds from 1,000,050), writes docs/data/rotor_divergence_study.json and
rewrites the block ``rotor-benchmark-divergence`` of docs/RESIDUAL_RL.md.
"""

import argparse
import json
import shlex
import sys

import torch

from agents import rotor_divergence
from agents.evaluate import load_pretrained_rotor
from quad_env import docblocks

parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
parser.add_argument("--episodes", type=int, default=rotor_divergence.DEFAULT_EPISODES)
args = parser.parse_args()
if args.episodes < 2:
    parser.error("--episodes must be at least 2")  # (exit status 2)
torch.set_num_threads(1)
loaded = load_pretrained_rotor()
spec = loaded[0][1]
result = rotor_divergence.study([(seed, model, s) for model, s, seed, _ in loaded], spec.env_id, spec.env_kwargs,
                                episodes=args.episodes)
result["models"] = [path for *_, path in loaded]
result["command"] = " ".join(["python scripts/rotor_divergence_study.py"] + [shlex.quote(a) for a in sys.argv[1:]])
rotor_divergence.DATA.write_text(json.dumps(result, indent=1) + "\n")
print(rotor_divergence.markdown())
print("rewrote:", ", ".join(docblocks.update_all()) or "nothing (up to date)")
