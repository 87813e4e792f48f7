"""Tune the rotor benchmark expert's model of the motors (agents/rotor_expert.py) and rewrite the
doc block that quotes it.

    python scripts/rotor_expert_tuning.py

Writes docs/data/rotor_expert_tuning.json, then the generated blocks (docs/RESIDUAL_RL.md:
rotor-benchmark-expert). About five minutes on two cores.
"""

import argparse

from agents import rotor_expert
from quad_env import docblocks

argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).parse_args()
data = rotor_expert.tune()
rotor_expert.save(data)
print(rotor_expert.markdown())
for changed in docblocks.update_all():
    print("rewrote", changed)
