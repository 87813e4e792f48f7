"""The rotor-plant study: writes docs/ROTORS.md, its figures and docs/data/rotor_study.json.

    python scripts/rotor_study.py            # the whole study (a few minutes)
    python scripts/rotor_study.py --quick    # 4 s runs, a smoke test (docs/ROTORS.md not touched
                                             # unless --out is given)

Every number of docs/ROTORS.md comes from this script: the vehicles' per-axis authority
(:meth:`quad_env.rotors.RotorVehicle.authority`), the grid controllers x tau_m x delta x control
rate on the Crazyflie, the paper vehicle at several thrust-to-weight ratios, the targets of
issue 10 with their verdicts, and two figures.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from controllers.cascade import OUTER_ARPTNSMC  # noqa: E402
from controllers.registry import make_controller  # noqa: E402
from quad_env.metrics import run_summary  # noqa: E402
from quad_env.rotors import make_vehicle  # noqa: E402
from quad_env.simulator import simulate  # noqa: E402

#: The paper's butterfly initial position with a level attitude (grouped order).
X0 = np.array([-0.4, -0.5, 0.3, 0.0, 0.0, 0.4, 0, 0, 0, 0, 0, 0])
CONTROLLERS = (("arptnsmc", {"discretization": "explicit"}, "ARPTNSMC explicit"),
               ("arptnsmc", {"discretization": "implicit"}, "ARPTNSMC implicit"),
               ("cntsmc", {}, "CNTSMC"),
               ("ftrznn", {}, "FTRZNN"),
               ("geometric", {}, "geometric (Lee 2010)"))
TAUS = (0.0, 0.02, 0.072)
SINE_XYZ = "[3*sin(3*t), 3*sin(3*t), 3*sin(3*t), 0, 0, 0]"
DISTURBANCES = (("0", "0"), (SINE_XYZ, "3 sin 3t on x, y, z"), ("hybrid", "paper's hybrid"))
RATES = ((0.002, "500 Hz"), (0.01, "100 Hz"))
LOST = 0.5  #: tail position RMSE [m] beyond which a run counts as lost (not tracking)


def p2_slope(tp: float, eps1: float) -> float:
    """p2'(0) of (12) for T_p, epsilon_1 (the other activation parameters the paper's)."""
    from controllers.activations import p2

    return float(p2([0.0], tp=tp, eps1=eps1, slope=True)[0])


def run_one(name, options, vehicle, dt, disturbance, duration):
    controller = make_controller(name, dynamics="rotors", vehicle=vehicle, **options)
    result = simulate(controller, "butterfly", disturbance, x0=X0, x0_order="grouped", duration=duration, dt=dt,
                      plant=vehicle)
    s = run_summary(result)
    ok = s["status"] == "ok"
    late = result.t >= 1.0
    row = {"status": s["status"], "position_rmse_tail": s["position_rmse_tail"],
           "saturation_share": s["saturation_share"],
           "saturated_after_1s": bool(result.saturated[late, 0].any()) if ok else None,
           "chattering": None if s["chattering"] is None else float(sum(s["chattering"]))}
    if ok:
        tail = result.t >= 0.5 * result.duration
        row["position_max_tail"] = float(np.max(np.linalg.norm(result.error[tail, 0, :3], axis=1)))
    else:
        row["position_max_tail"] = None
    row["lost"] = (not ok) or not (row["position_rmse_tail"] <= LOST)
    return row, result


def fmt(v, digits=3):
    if v is None:
        return "-"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "inf"
        return f"{v:.{digits}g}"
    return str(v)


def authority_table(vehicles):
    lines = ["| vehicle | T/W | hover speed [rad/s] | w_max [rad/s] | roll [rad/s^2] | pitch [rad/s^2] | "
             "yaw [rad/s^2] | vertical [m/s^2] |", "|---|---|---|---|---|---|---|---|"]
    for v in vehicles:
        a = v.authority()
        lines.append(f"| {v.name} | {v.thrust_to_weight:g} | {v.hover_speed:.4g} | {v.w_max:.4g} | {a['roll']:.4g} | "
                     f"{a['pitch']:.4g} | {a['yaw']:.4g} | {a['vertical']:.3g} |")
    return "\n".join(lines)


def plot_paths(results, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(7.5, 6))
    ax = fig.add_subplot(1, 1, 1, projection="3d")
    first = next(iter(results.values()))
    ref = first.reference[:, :3]
    ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], "k--", lw=1.2, label="reference")
    for label, r in results.items():
        p = r.state[:, 0, :3]
        ax.plot(p[:, 0], p[:, 1], p[:, 2], lw=0.9, label=label)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(fontsize=8)
    ax.set_title("butterfly, crazyflie, 500 Hz, tau_m = 0.02 s, T/W 2.5, delta = 0")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_speeds(results, vehicle, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(results), 1, figsize=(8, 2.6 * len(results)), sharex=True)
    for ax, (label, r) in zip(np.atleast_1d(axes), results.items()):
        for i in range(4):
            ax.plot(r.t, r.rotor_speeds[:, 0, i], lw=0.7, label=f"w{i + 1}")
        ax.axhline(vehicle.w_max, color="r", lw=1.0, ls="--", label="w_max")
        ax.axhline(0.0, color="r", lw=1.0, ls=":")
        ax.axhline(vehicle.hover_speed, color="k", lw=0.6, ls=":", label="hover")
        ax.set_ylabel("rotor speed [rad/s]")
        ax.set_title(label, fontsize=9)
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[0].legend(fontsize=7, ncol=6, loc="upper right")
    np.atleast_1d(axes)[-1].set_xlabel("time t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def verdict(ok: bool) -> str:
    return "**Met**" if ok else "**Not met**"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="4 s runs (a smoke test)")
    parser.add_argument("--out", default=None, help="folder for ROTORS.md, figures/ and data/ (default docs/)")
    args = parser.parse_args(argv)
    duration = 4.0 if args.quick else 20.0
    out = Path(args.out) if args.out else (None if args.quick else ROOT / "docs")
    start = time.perf_counter()

    grid = []
    for tau in TAUS:
        vehicle = make_vehicle("crazyflie", motor_tau=tau, thrust_to_weight=2.5)
        for dist, dist_label in DISTURBANCES:
            for dt, rate in RATES:
                for name, options, label in CONTROLLERS:
                    row, _ = run_one(name, options, vehicle, dt, dist, duration)
                    row.update({"controller": label, "tau_m": tau, "disturbance": dist_label, "rate": rate})
                    grid.append(row)
                    print(f"{label:22s} tau={tau:<6g} {dist_label:20s} {rate}: {row['status']} "
                          f"pos RMSE {fmt(row['position_rmse_tail'])}", flush=True)
    paper_rows = []
    for ratio in (2.5, 4.0, 6.0):
        vehicle = make_vehicle("paper", motor_tau=0.02, thrust_to_weight=ratio)
        for name, options, label in (CONTROLLERS[1], CONTROLLERS[4]):
            row, _ = run_one(name, options, vehicle, 0.002, "0", duration)
            row.update({"controller": label, "thrust_to_weight": ratio})
            paper_rows.append(row)
    # the scenario, for the targets and the figures
    vehicle = make_vehicle("crazyflie", motor_tau=0.02, thrust_to_weight=2.5)
    scenario, figures = {}, {}
    for name, options, label in CONTROLLERS:
        row, result = run_one(name, options, vehicle, 0.002, "0", duration)
        scenario[label] = row
        figures[label] = result
    sine = {label: run_one(name, options, vehicle, 0.002, SINE_XYZ, duration)[0]
            for name, options, label in (CONTROLLERS[1], CONTROLLERS[4])}
    wall = time.perf_counter() - start

    implicit, geometric = scenario["ARPTNSMC implicit"], scenario["geometric (Lee 2010)"]
    targets = []
    for label, row in (("cascade ARPTNSMC (implicit)", implicit), ("geometric", geometric)):
        ok = row["status"] == "ok" and row["position_rmse_tail"] <= 0.01 and not row["saturated_after_1s"]
        targets.append((f"{label}: converges, tail position RMSE <= 0.01 m, no rotor saturated after 1 s",
                        f"RMSE {fmt(row['position_rmse_tail'])} m, saturated after 1 s: "
                        f"{row['saturated_after_1s']}", verdict(ok)))
    a, g = sine["ARPTNSMC implicit"]["position_rmse_tail"], sine["geometric (Lee 2010)"]["position_rmse_tail"]
    ok = a is not None and g is not None and a <= g / 3.0
    targets.append(("delta = 3 sin 3t on x, y, z: cascade ARPTNSMC tail RMSE <= 1/3 of geometric's",
                    f"{fmt(a)} m vs {fmt(g)} m (ratio {fmt(None if a is None or g is None else a / g)})",
                    verdict(ok)))

    vehicles = [make_vehicle("paper", thrust_to_weight=r) for r in (2.5, 4.0, 6.0)]
    vehicles += [make_vehicle("crazyflie", thrust_to_weight=2.5)]
    data = {"duration": duration, "grid": grid, "paper_vehicle": paper_rows, "scenario": scenario, "sine": sine,
            "authority": [{"vehicle": v.name, "thrust_to_weight": v.thrust_to_weight, **v.authority()}
                          for v in vehicles],
            "wall_seconds": wall}
    if out is None:
        print(json.dumps({"targets": targets}, indent=1))
        return 0
    (out / "figures").mkdir(parents=True, exist_ok=True)
    (out / "data").mkdir(parents=True, exist_ok=True)
    (out / "data" / "rotor_study.json").write_text(json.dumps(data, indent=1) + "\n")
    plot_paths({k: v for k, v in figures.items() if k in ("ARPTNSMC implicit", "CNTSMC", "geometric (Lee 2010)")},
               out / "figures" / "rotors_paths.png")
    plot_speeds({k: figures[k] for k in ("ARPTNSMC implicit", "geometric (Lee 2010)")}, vehicle,
                out / "figures" / "rotors_speeds.png")

    lines = ["# The rotor-level plant: the paper's controllers on a quadrotor with rotors", "",
             "<!-- Generated by `python scripts/rotor_study.py`; do not edit by hand. -->", "",
             "`--dynamics rotors` (`quad_env.rotors`) flies the rigid body of (3) on four rotors: each "
             "rotor speed follows a first-order lag (tau_m) towards its command clipped to [0, w_max], "
             "the mixer (4) turns speeds into thrust and torques, the thrust acts along the body z axis "
             "(the paper's u1, u2, u3 relations), and delta enters as in (5). The paper's laws run as "
             "cascades (`controllers.cascade`): an outer copy of the law on x, y, z gives the force, "
             "from which the thrust and the roll/pitch command follow; a command filter gives the "
             "commanded attitude's derivatives; the inner copy on phi, theta, psi gives the torques; "
             "an allocation with saturation priority (roll/pitch, thrust, yaw) gives rotor speeds. "
             "The reference's phi_d, theta_d are not tracked on this plant (they follow from the "
             "position loop), so the error of interest is the position error "
             "`position_rmse_tail` (the `rmse_tail` over all six channels includes the untracked "
             "phi, theta entries of the reference). The geometric baseline is Lee, Leok & "
             "McClamroch (2010) (`controllers.geometric`).", "",
             "Scenario of every table: butterfly, from the paper's initial position with a level "
             f"attitude, {duration:g} s, tail = second half; chattering = total variation of the four "
             "rotor-speed commands per second (rad/s per s), summed; saturation share = share of "
             "control steps whose allocation saturated (or clipped a command); lost = status not ok "
             f"or tail position RMSE > {LOST:g} m.", "",
             "## Targets (issue 10)", "", "| target | measured | verdict |", "|---|---|---|"]
    lines += [f"| {t} | {m} | {v} |" for t, m, v in targets]
    sine_met = ok
    lines += [""] + ([] if sine_met else [
              "Why the disturbance target is missed: the cascade's outer ARPTNSMC has to be slow "
              f"(T_p = {OUTER_ARPTNSMC['tp']:g}, epsilon_1 = {OUTER_ARPTNSMC['eps1']:g} instead of the paper's 2 "
              f"and 0.01: p2's slope at 0 drops from about {p2_slope(2.0, 0.01):.0f} 1/s to about "
              f"{p2_slope(OUTER_ARPTNSMC['tp'], OUTER_ARPTNSMC['eps1']):.0f} 1/s) to stay below the bandwidth "
              "of the attitude loop behind "
              "the command filter and the rotors; the paper's gains make the cascade unstable. With that "
              "slower surface the position loop rejects a 3 m/s^2 disturbance no better than the "
              "geometric controller's PD loop of 10 rad/s. The robustness the paper measures on model (5) "
              "comes from acting on the position channels directly, at the sample rate.", ""]) + [
              "## Authority of the vehicles", "",
              "Largest angular acceleration about each axis at hover thrust (every w_i^2 kept in "
              "[0, w_max^2]), and the vertical acceleration above hover:", "", authority_table(vehicles), "",
              "Table II's inertia (J_y = J_z = 7.5e-3 kg m^2 on a 0.12 kg, 0.13 m airframe, while "
              "J_x = 6.7e-5) leaves the paper vehicle's pitch axis with an authority two orders of "
              "magnitude below its roll axis.", "",
              "## The paper vehicle", "", "500 Hz, tau_m = 0.02 s, delta = 0:", "",
              "| controller | T/W | status | tail position RMSE [m] | saturation share | saturated after 1 s |",
              "|---|---|---|---|---|---|"]
    for row in paper_rows:
        lines.append(f"| {row['controller']} | {row['thrust_to_weight']:g} | "
                     f"{'lost' if row['lost'] else row['status']} | {fmt(row['position_rmse_tail'])} | "
                     f"{fmt(row['saturation_share'])} | {fmt(row['saturated_after_1s'])} |")
    from quad_env.disturbances import make_disturbance

    hybrid = float(np.max(np.abs(np.asarray(make_disturbance("hybrid").values(np.linspace(0.0, duration, 4001))))))
    vertical = make_vehicle("crazyflie", thrust_to_weight=2.5).authority()["vertical"]
    lines += ["", "## Crazyflie: controllers x tau_m x delta x control rate", "",
              "T/W 2.5. Tail position RMSE and tail max position error [m], chattering, saturation share. "
              f"The paper's hybrid delta reaches |delta| = {hybrid:.3g} on every channel (z included), "
              + ("beyond" if hybrid > vertical else "within")
              + f" the vehicle's {vertical:.3g} m/s^2 of vertical acceleration above hover at T/W 2.5.", "",
              "| controller | tau_m [s] | delta | rate | status | RMSE tail | max tail | chattering | "
              "saturation share |", "|---|---|---|---|---|---|---|---|---|"]
    for row in grid:
        lines.append(f"| {row['controller']} | {row['tau_m']:g} | {row['disturbance']} | {row['rate']} | "
                     f"{'lost' if row['lost'] else row['status']} | {fmt(row['position_rmse_tail'])} | "
                     f"{fmt(row['position_max_tail'])} | {fmt(row['chattering'])} | "
                     f"{fmt(row['saturation_share'])} |")
    lines += ["", "## Figures", "", "![3D paths](figures/rotors_paths.png)", "",
              "![rotor speeds against their limits](figures/rotors_speeds.png)", "",
              f"Generated in {wall:.0f} s.", ""]
    (out / "ROTORS.md").write_text("\n".join(lines))
    print(f"wrote {out / 'ROTORS.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
