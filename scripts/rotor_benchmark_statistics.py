"""Measure what the experts do on the rotor benchmark and rewrite the doc block that quotes it.

    python scripts/rotor_benchmark_statistics.py [--episodes 512] [--seed 900000]

Writes docs/data/rotor_benchmark_statistics.json (agents.rotor_statistics.measure), then the
generated blocks (docs/RESIDUAL_RL.md: rotor-benchmark-statistics). About ten minutes.
"""

import argparse

from agents import rotor_statistics
from quad_env import docblocks

parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
parser.add_argument("--episodes", type=int, default=512)
parser.add_argument("--seed", type=int, default=900_000)
args = parser.parse_args()

stats = rotor_statistics.measure(args.episodes, args.seed)
rotor_statistics.save(stats)
print(rotor_statistics.markdown())
for changed in docblocks.update_all():
    print("rewrote", changed)
