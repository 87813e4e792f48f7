"""Side-by-side speed of quadtrack and crazyflow on this machine, in one run.

    python scripts/peer_comparison.py [--peer-python PYTHON] [--sizes 1 64 1024 4096 16384]
                                      [--out docs/data/peer_comparison.json] [--figure FILE.png]

quadtrack: the closed loop of ``quadtrack bench`` (ARPTNSMC + RK4, butterfly, dt = 1 ms) and
the batched vector environment (``QuadTrackingResidual-v0``) at each N. crazyflow (JAX on
CPU, Mellinger controller, first-principles dynamics) is measured by the shared peer script
``../shared/bench/crazyflow_bench.py`` when crazyflow is importable: in this interpreter, or
in the one given by ``--peer-python`` (a throwaway virtual environment: this script installs
nothing). Without crazyflow the peer's rows are left out and the JSON says why.

The measurements alternate per N (quadtrack's closed loop, the peer right after it, then the
vector env) so that a change of load on a shared machine hits both figures of a ratio alike;
compare the ratios. The vector env is timed as ``quadtrack bench`` times it
(:func:`quad_env.envs.benchmark._interleaved_rates`): runs of about a second from a reset (at
most one episode), alternating with closed-loop runs at the same N; its row's ``vector_share``
is the median of those runs' paired ratios, the table's "vector env / closed loop".
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from quad_env.benchmark import PEER_SCRIPT, machine_label, peer_rate  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--peer-python", default=sys.executable,
                        help="the Python that has crazyflow installed (default: this one)")
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 1024, 4096, 16384])
    parser.add_argument("--out", default=str(ROOT / "docs" / "data" / "peer_comparison.json"))
    parser.add_argument("--figure", default=None, help="also draw the rates against N into this PNG")
    args = parser.parse_args()

    from quad_env.benchmark import drone_steps_per_second, machine_facts
    from quad_env.envs.benchmark import _interleaved_rates

    peer_ok = PEER_SCRIPT.exists()
    rows = []
    for n in args.sizes:
        row = {"n": n, "closed_loop": drone_steps_per_second(n, target_seconds=1.0, repeats=5)}
        row["crazyflow"] = peer_rate(args.peer_python, n) if peer_ok else None  # right after: the ratio's pair
        row["vector_env"] = None
        if n > 1:  # as quadtrack bench times it: runs of about a second alternating with the closed loop's
            vector, closed, share = _interleaved_rates(n, max(50, min(2000, 400_000 // n)), 5, 1.0)
            row.update(vector_env=vector, vector_closed_loop=closed, vector_share=share)
        rows.append(row)
        print(json.dumps(row), flush=True)
    result = {**machine_facts(), "rows": rows,
              "peer": "crazyflow (../shared/bench/crazyflow_bench.py)" if any(r["crazyflow"] for r in rows)
              else "crazyflow not importable in " + args.peer_python}
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w", encoding="utf-8") as handle:
        json.dump(result, handle, indent=1)
        handle.write("\n")
    if args.figure:
        import matplotlib

        matplotlib.use("Agg")
        from matplotlib.figure import Figure

        fig = Figure(figsize=(7, 4.5))
        ax = fig.subplots()
        for key, label in (("closed_loop", "quadtrack closed loop (ARPTNSMC + RK4)"),
                           ("vector_env", "quadtrack vector env"), ("crazyflow", "crazyflow (Mellinger, JAX CPU)")):
            pts = [(r["n"], r[key]) for r in rows if r[key]]
            if pts:
                ax.loglog(*zip(*pts), marker="o", label=label)
        ax.set_xlabel("drones N")
        ax.set_ylabel("drone-steps per second")
        ax.set_title(f"{result['date']}, {machine_label(result)}, {result['cpus']} CPUs")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
        fig.savefig(args.figure, dpi=110, bbox_inches="tight")
    return 0


if __name__ == "__main__":
    sys.exit(main())
