"""What the shipped rotor-benchmark residuals learned (agents/rotor_analysis.py), into the docs.

    python scripts/rotor_residual_analysis.py [--episodes 20]

Flies every shipped residual (``quadtrack evaluate --pretrained rotor``: agents/pretrained/rotor/)
on its analysis episodes, fits its x, y, z residual to the disturbance, the position feedback and
the reference's jerk, writes docs/data/rotor_residual_analysis.json and rewrites the block
``rotor-benchmark-learned`` of docs/RESIDUAL_RL.md.
"""

import argparse
import json
import shlex
import sys

import torch

from agents import rotor_report
from agents.evaluate import load_pretrained_rotor
from agents.rotor_analysis import analyse
from quad_env import docblocks

parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
parser.add_argument("--episodes", type=int, default=20)
args = parser.parse_args()
if args.episodes < 2:
    sys.exit("error: --episodes must be at least 2")
torch.set_num_threads(1)
loaded = load_pretrained_rotor()
spec = loaded[0][1]
result = analyse([(seed, model, s) for model, s, seed, _ in loaded], spec.env_id, spec.env_kwargs,
                 episodes=args.episodes)
result["models"] = [path for *_, path in loaded]
result["command"] = " ".join(["python scripts/rotor_residual_analysis.py"] + [shlex.quote(a) for a in sys.argv[1:]])
rotor_report.LEARNED.write_text(json.dumps(result, indent=1) + "\n")
print(rotor_report.learned_markdown())
print("rewrote:", ", ".join(docblocks.update_all()) or "nothing (up to date)")
