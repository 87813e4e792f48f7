"""Run the README's example commands and save what they print (docs/data/readme_examples.json).

    python scripts/readme_examples.py [--out docs/data/readme_examples.json]
    python scripts/update_docs.py        # then the README's readme-* blocks show it

Each command of ``quad_env.examples.EXAMPLES`` runs as a user runs it: ``quadtrack``
in a fresh process (``python -m quad_env.cli``), in a temporary folder for the files it writes.
A command that fails stops the script with its stderr (exit status 1).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "docs" / "data" / "readme_examples.json"))
    args = parser.parse_args(argv)

    from quad_env.benchmark import machine_facts
    from quad_env.examples import EXAMPLES

    examples = {}
    with tempfile.TemporaryDirectory() as folder:
        for name, command in EXAMPLES.items():
            run = subprocess.run([sys.executable, "-m", "quad_env.cli", *command], cwd=folder, capture_output=True,
                                 text=True)
            if run.returncode != 0:
                print(f"readme_examples.py: quadtrack {' '.join(command)} exited {run.returncode}:\n{run.stderr}",
                      file=sys.stderr)
                return 1
            examples[name] = {"argv": list(command), "output": run.stdout}
            print(f"{name}: quadtrack {' '.join(command)}")
    out = {**machine_facts(), "examples": examples}
    Path(args.out).write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
