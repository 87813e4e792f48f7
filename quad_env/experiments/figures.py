"""Figure makers of the reproduction: one function per figure of Section V (PNG, Agg).

Every function takes already computed runs (:class:`~quad_env.experiments.runner.Run`)
and a path, draws with matplotlib's object API (no global pyplot state, so it is safe
inside tests and other programs) and writes a PNG. Conventions: the reference is red and
dashed, ARPTNSMC blue, CNTSMC green, FTRZNN orange; norms are drawn on a log scale with
the band epsilon_1 (dotted) and T_p (grey) marked.
"""

from __future__ import annotations

import numpy as np

from controllers.registry import color as controller_color
from controllers.registry import label as controller_label

DPI = 110
REFERENCE_STYLE = {"color": "red", "linestyle": "--", "linewidth": 1.4}
FLOOR = 1e-12  # log-scale floor for exact zeros

STATE_LABELS = ("x [m]", "y [m]", "z [m]", "φ [rad]", "θ [rad]", "ψ [rad]")
INPUT_LABELS = ("u1 [N]", "u2 [N]", "u3 [N]", "u4 [N·m]", "u5 [N·m]", "u6 [N·m]")

#: File names of every figure ``quadtrack reproduce`` writes.
FIGURE_FILES = (
    "fig02_memberships.png",
    "fig03_tsfls_surfaces.png",
    "fig04_butterfly_paths_delta0.png",
    "fig05_butterfly_states_delta0.png",
    "fig06_butterfly_norms_delta0.png",
    "fig07_initial_states_and_tp.png",
    "fig08_butterfly_paths_delta3.png",
    "fig09_butterfly_states_delta3.png",
    "fig10_butterfly_norms_delta3.png",
    "fig11_time_varying_disturbances.png",
    "fig12_control_inputs_fuzzy_vs_constant.png",
    "fig13_lissajous_paths_delta0.png",
    "fig14_lissajous_errors.png",
    "sampling_control_period.png",
    "discretization.png",
)


def _figure(width, height):
    import mpl_toolkits.mplot3d  # noqa: F401  (registers the 3d projection)
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), dpi=DPI, layout="constrained")


def _save(fig, path) -> None:
    fig.savefig(path, dpi=DPI)


def _color(run, index=0):
    if run.scenario.controller == "arptnsmc" and run.scenario.label.startswith("Γ0"):
        return f"C{index}"
    return controller_color(run.scenario.controller) or f"C{index}"


def _positive(values):
    return np.maximum(np.asarray(values, dtype=float), FLOOR)


def _valid_length(run) -> int:
    """Number of records before the run stopped (the simulator freezes the rest)."""
    if run.stopped_at is None:
        return len(run.t)
    return max(1, min(int(run.result.steps[run.drone]), len(run.t)))


def _mark_stop(ax, run, y, color):
    """An x where a run stopped (diverged or singular)."""
    if run.stopped_at is not None:
        k = min(int(run.result.steps[run.drone]), len(run.t) - 1)
        k = max(k - 1, 0)
        ax.plot([run.t[k]], [max(float(y[k]), FLOOR)], marker="x", color=color, markersize=10, mew=2.5)


def _norm_axes(ax, runs, which, title, band=None, tp=None, xmax=None, onset=None, tp_label=None):
    for i, run in enumerate(runs):
        y = np.linalg.norm(run.error if which == "error" else run.sliding, axis=1)
        color = _color(run, i)
        label = run.scenario.name + ("" if run.stopped_at is None else f" (diverged at {run.stopped_at:.3g} s)")
        n = _valid_length(run)
        ax.semilogy(run.t[:n], _positive(y[:n]), color=color, lw=1.3, label=label)
        _mark_stop(ax, run, y, color)
    if band is not None and which == "error":
        ax.axhline(band, color="k", ls=":", lw=1.0, label=f"band ε1 = {band:g}")
    if tp is not None:
        ax.axvline(tp, color="grey", ls="-.", lw=1.0, label=tp_label or f"T_p = {tp:g} s")
    if onset is not None:
        ax.axvline(onset, color="purple", ls=":", lw=1.2, label=f"disturbance on at {onset:g} s")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("‖ε(t)‖₂ [m, rad]" if which == "error" else "‖s(t)‖₂ [m/s, rad/s]")
    if xmax is not None:
        ax.set_xlim(0, xmax)
    ax.set_title(title)
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=8, loc="best", framealpha=0.85)


# ---------------------------------------------------------------------------------
# Figs. 2 and 3: the TSFLS
# ---------------------------------------------------------------------------------
def fig2_memberships(path, config=None) -> None:
    """Fig. 2: the Gaussian membership functions (13) of chi_1 and chi_2."""
    from controllers.fuzzy import FuzzyGainConfig

    config = config or FuzzyGainConfig()
    fig = _figure(11, 4)
    for k, (which, names, top, label) in enumerate(((1, ("AZ", "PS", "PM", "PL"), config.chi1_max, "χ1 = |ξ|"),
                                                    (2, ("PS", "PM", "PL"), config.chi2_max, "χ2 = |ξ̇|"))):
        ax = fig.add_subplot(1, 2, k + 1)
        chi = np.linspace(0.0, 1.2 * top, 600)
        m = config.memberships(chi, which=which)
        for j, name in enumerate(names):
            ax.plot(chi, m[:, j], lw=2, label=name)
        ax.axvline(top, color="grey", ls=":", lw=1, label="end of universe (inputs clipped)")
        ax.set_xlabel(label + (" [units of ξ]" if which == 1 else " [units of ξ per s]"))
        ax.set_ylabel("degree of membership M(χ)")
        ax.set_ylim(-0.02, 1.05)
        ax.set_title(f"input χ{which}")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Fig. 2: Gaussian membership functions M(χ) = exp(-(χ - o1)² / (2 o2²))")
    _save(fig, path)


def fig3_surfaces(path, config=None) -> None:
    """Fig. 3: the TSFLS output varrho over (chi_1, chi_2) for both rule bases."""
    from controllers.fuzzy import FuzzyGainConfig, fuzzy_gain

    config = config or FuzzyGainConfig()
    chi1 = np.linspace(0.0, config.chi1_max, 61)
    chi2 = np.linspace(0.0, config.chi2_max, 61)
    c1, c2 = np.meshgrid(chi1, chi2)
    fig = _figure(12, 5)
    for k, (sign, title) in enumerate(((1.0, "first rule base (ξ·ξ̇ ≥ 0)"), (-1.0, "second rule base (ξ·ξ̇ < 0)"))):
        # xi = chi_1 > 0 and xi' = sign * chi_2; chi_2 = 0 counts as xi xi' >= 0 (first base),
        # so the second surface uses a tiny negative xi' on that edge.
        xi_dot = sign * c2 if sign > 0 else -np.maximum(c2, 1e-12)
        rho = fuzzy_gain(c1, xi_dot, config)
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        ax.plot_surface(c1, c2, rho, cmap="viridis", linewidth=0, antialiased=True)
        ax.set_xlabel("χ1 = |ξ|")
        ax.set_ylabel("χ2 = |ξ̇| [1/s]")
        ax.set_zlabel("ϱ")
        ax.set_title(title)
        ax.view_init(elev=25, azim=-130)
    fig.suptitle("Fig. 3: output ϱ of the TSFLS over (χ1, χ2)")
    _save(fig, path)


# ---------------------------------------------------------------------------------
# Paths, states, norms (Figs. 4-6, 8-10, 13)
# ---------------------------------------------------------------------------------
def paths_figure(path, runs, title) -> None:
    """3D path (x, y, z) and 2D path (x, y) of each run against the reference."""
    fig = _figure(13, 5.5)
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    ref = runs[0].reference[:, :3]
    for i, run in enumerate(runs):
        pos = run.state[:, :3]
        color = _color(run, i)
        ax3.plot(pos[:, 0], pos[:, 1], pos[:, 2], color=color, lw=1.2, label=run.scenario.name)
        ax2.plot(pos[:, 0], pos[:, 1], color=color, lw=1.2, label=run.scenario.name)
        ax3.scatter([pos[0, 0]], [pos[0, 1]], [pos[0, 2]], color=color, marker="o", s=25)
        ax2.plot([pos[0, 0]], [pos[0, 1]], color=color, marker="o")
    ax3.plot(ref[:, 0], ref[:, 1], ref[:, 2], label="reference", **REFERENCE_STYLE)
    ax2.plot(ref[:, 0], ref[:, 1], label="reference", **REFERENCE_STYLE)
    ax2.plot([], [], "ko", label="start")
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    ax3.set_title("(a) 3D path")
    ax3.legend(fontsize=8, loc="upper left")
    ax2.set_xlabel("x [m]")
    ax2.set_ylabel("y [m]")
    ax2.set_title("(b) 2D path (x-y)")
    ax2.set_aspect("equal", adjustable="datalim")
    ax2.grid(True, alpha=0.3)
    ax2.legend(fontsize=8, loc="best")
    fig.suptitle(title)
    _save(fig, path)


def states_figure(path, runs, title, zoom=1.5) -> None:
    """The six states against time (left: whole run; right: the first ``zoom`` seconds)."""
    fig = _figure(12, 14)
    axes = fig.subplots(6, 2, sharex="col")
    t = runs[0].t
    ref = runs[0].reference[:, :6]
    zoom_mask = t <= zoom
    for j in range(6):
        for c, mask in enumerate((slice(None), zoom_mask)):
            ax = axes[j, c]
            for i, run in enumerate(runs):
                ax.plot(t[mask], run.state[mask, j], color=_color(run, i), lw=1.2, label=run.scenario.name)
            ax.plot(t[mask], ref[mask, j], label="reference", **REFERENCE_STYLE)
            ax.set_ylabel(STATE_LABELS[j])
            ax.grid(True, alpha=0.3)
            if j == 0:
                ax.set_title("whole run" if c == 0 else f"first {zoom:g} s")
                if c == 1:
                    ax.legend(fontsize=8, loc="best")
    axes[-1, 0].set_xlabel("time t [s]")
    axes[-1, 1].set_xlabel("time t [s]")
    fig.suptitle(title)
    _save(fig, path)


def norms_figure(path, runs, title, band, tp) -> None:
    """||s(t)|| and ||eps(t)|| of each run (log scale)."""
    fig = _figure(13, 4.8)
    ax1, ax2 = fig.subplots(1, 2)
    _norm_axes(ax1, runs, "sliding", "(a) sliding variable ‖s(t)‖₂", tp=tp / 2, tp_label=f"T_p/2 = {tp / 2:g} s")
    _norm_axes(ax2, runs, "error", "(b) tracking error ‖ε(t)‖₂", band=band, tp=tp)
    fig.suptitle(title)
    _save(fig, path)


# ---------------------------------------------------------------------------------
# Fig. 7
# ---------------------------------------------------------------------------------
def fig7_figure(path, fixed_runs, adaptive_runs, tp_runs, band, dt, kappa, xmax=4.0) -> None:
    """Fig. 7: ||eps|| from Gamma_0^(p) (fixed period and adaptive period) and for several T_p."""
    fig = _figure(17, 5)
    a, b, c = fig.subplots(1, 3)
    setting = " (default)" if abs(dt - 1e-3) < 1e-15 else ""
    _norm_axes(a, fixed_runs, "error", f"(a) Γ0^(p), fixed period dt = {dt:g} s{setting}",
               band=band, tp=2.0, xmax=xmax)
    _norm_axes(b, adaptive_runs, "error", f"(a') Γ0^(p), adaptive period (κ = {kappa:g}), designed χ2",
               band=band, tp=2.0, xmax=xmax)
    for i, run in enumerate(tp_runs):
        y = run.error
        tp = run.scenario.tp
        color = f"C{i}"
        n = _valid_length(run)
        c.semilogy(run.t[:n], _positive(np.linalg.norm(y, axis=1)[:n]), color=color, lw=1.3, label=run.scenario.name)
        c.axvline(tp, color=color, ls="-.", lw=0.9)
        _mark_stop(c, run, np.linalg.norm(y, axis=1), color)
    c.axhline(band, color="k", ls=":", lw=1.0, label=f"band ε1 = {band:g}")
    c.set_xlim(0, min(xmax + 1.0, max(r.scenario.tp for r in tp_runs) + 1.0))
    c.set_xlabel("time t [s]")
    c.set_ylabel("‖ε(t)‖₂ [m, rad]")
    c.set_title(f"(b) several T_p (dash-dot: t = T_p), dt = {dt:g} s")
    c.grid(True, alpha=0.3)
    c.legend(fontsize=8, loc="upper right")
    fig.suptitle("Fig. 7: ARPTNSMC tracking error from various initial states Γ0 and T_p (δ = 0)")
    _save(fig, path)


# ---------------------------------------------------------------------------------
# Figs. 11, 14: norms under several disturbances
# ---------------------------------------------------------------------------------
def error_panels_figure(path, panels, title, band, tp) -> None:
    """2 x 2 panels of ||eps(t)||; ``panels`` is a list of (title, runs, onset)."""
    fig = _figure(14, 9)
    axes = fig.subplots(2, 2).ravel()
    for ax, (panel_title, runs, onset) in zip(axes, panels):
        _norm_axes(ax, runs, "error", panel_title, band=band, tp=tp, onset=onset)
    fig.suptitle(title)
    _save(fig, path)


# ---------------------------------------------------------------------------------
# Fig. 12
# ---------------------------------------------------------------------------------
def fig12_figure(path, runs, title, window=(10.0, 10.1)) -> None:
    """Control inputs u1..u6 of the fuzzy and constant-gain ARPTNSMC (whole run and a zoom)."""
    fig = _figure(13, 14)
    axes = fig.subplots(6, 2, sharex="col")
    t = runs[0].t
    lo, hi = window
    zoom = (t >= lo) & (t <= hi)
    if not np.any(zoom):
        lo, hi = 0.5 * t[-1], 0.5 * t[-1] + 0.1
        zoom = (t >= lo) & (t <= hi)
    for j in range(6):
        for c, mask in enumerate((slice(None), zoom)):
            ax = axes[j, c]
            # constant gain first so the fuzzy curve stays visible on top
            for run in sorted(runs, key=lambda r: r.scenario.controller != "arptnsmc-const"):
                ax.plot(t[mask], run.control[mask, j], color=_color(run), lw=0.8 if c == 0 else 1.2,
                        label=run.scenario.name, marker="." if c == 1 else None, markersize=2)
            ax.set_ylabel(INPUT_LABELS[j])
            ax.grid(True, alpha=0.3)
            if j == 0:
                ax.set_title("whole run" if c == 0 else f"zoom {lo:g}-{hi:g} s (each dot a control step)")
                if c == 0:
                    ax.legend(fontsize=8, loc="upper right")
    axes[-1, 0].set_xlabel("time t [s]")
    axes[-1, 1].set_xlabel("time t [s]")
    fig.suptitle(title)
    _save(fig, path)


# ---------------------------------------------------------------------------------
# Sampling study
# ---------------------------------------------------------------------------------
def sampling_figure(path, study, period_rows, settings) -> None:
    """(a) which Gamma_0^(p) converge at which fixed period; (b) tail error and (c) chattering
    index of the butterfly scenario against the control period."""
    fig = _figure(17, 5)
    a, b, c = fig.subplots(1, 3)
    markers = {"difference": ("o", -0.12), "designed": ("s", 0.12)}
    for mode, (marker, shift) in markers.items():
        rows = [r for r in study["fixed"] if r.extra["mode"] == mode]
        for r in rows:
            ok = r.status == "ok" and r.settling_time is not None
            a.plot(r.extra["dt"], r.extra["p"] + shift, marker=marker, ls="none", markersize=9,
                   color="tab:green" if ok else "tab:red", mfc="tab:green" if ok else "none", mew=2)
    periods = sorted(settings.fine_periods)
    x_adaptive = periods[-1] * 30.0
    for mode, (marker, shift) in markers.items():
        for r in (r for r in study["adaptive_rows"] if r.extra["mode"] == mode):
            ok = r.status == "ok" and r.settling_time is not None
            a.plot(x_adaptive, r.extra["p"] + shift, marker=marker, ls="none", markersize=9,
                   color="tab:blue" if ok else "tab:red", mfc="tab:blue" if ok else "none", mew=2)
    a.plot([], [], "o", color="k", label="χ2 by difference")
    a.plot([], [], "s", color="k", label="designed χ2")
    a.plot([], [], "o", color="tab:green", label="converged (fixed period)")
    a.plot([], [], "o", color="tab:blue", label="converged (adaptive period)")
    a.plot([], [], "o", color="tab:red", mfc="none", mew=2, label="diverged")
    a.set_xscale("log")
    a.set_xticks(periods + [x_adaptive])
    a.set_xticklabels([f"{p:g}" for p in periods] + ["adaptive"])
    a.minorticks_off()
    a.set_xlim(periods[0] / 3.0, x_adaptive * 3.0)
    a.set_yticks([1, 2, 3, 4])
    a.set_yticklabels([f"Γ0^({p})" for p in range(1, 5)])
    a.set_xlabel("control period [s]")
    a.set_title("(a) Fig. 7's initial states: fixed vs adaptive period")
    a.grid(True, alpha=0.3)
    a.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=3)
    for name in dict.fromkeys(r.scheme for r in period_rows):
        rows = [r for r in period_rows if r.scheme == name]
        dts = np.array([r.extra["dt"] for r in rows])
        color = controller_color(name) or "k"
        err = np.array([np.nan if r.max_error_tail is None else max(r.max_error_tail, FLOOR) for r in rows])
        chat = np.array([np.nan if r.chattering is None else r.chattering for r in rows])
        label = controller_label(name)
        b.loglog(dts, err, marker="o", color=color, label=label)
        c.loglog(dts, chat, marker="o", color=color, label=label)
        for r in rows:
            if r.status != "ok":
                for ax in (b, c):
                    ax.axvline(r.extra["dt"], color=color, ls=":", lw=1.5)
    b.set_xlabel("control period dt [s]")
    b.set_ylabel(f"tail max ‖ε‖₂ (t ≥ {settings.tail:g} s) [m, rad]")
    b.set_title("(b) butterfly, δ = 0: tail error (dotted: diverged)")
    b.grid(True, which="both", alpha=0.3)
    b.legend(fontsize=8)
    c.set_xlabel("control period dt [s]")
    c.set_ylabel("chattering index Σ_j TV(u_j)/s [N/s, N·m/s]")
    c.set_title("(c) chattering index against dt (dotted: diverged)")
    c.grid(True, which="both", alpha=0.3)
    c.legend(fontsize=8)
    fig.suptitle("Where sampling departs from the continuous-time claims")
    _save(fig, path)


# ---------------------------------------------------------------------------------
# Explicit against implicit discretisation
# ---------------------------------------------------------------------------------
DISCRETIZATION_STYLE = {"explicit": {"color": "tab:blue", "marker": "o", "ls": "--"},
                        "implicit": {"color": "tab:purple", "marker": "s", "ls": "-"}}


def discretization_figure(path, experiment, runner, settings) -> None:
    """(a) tail RMSE and (b) chattering index of explicit and implicit ARPTNSMC against the
    control period (butterfly; delta = 0 and 3 sin 3t); (c) settling time from Fig. 7's
    initial states at the settings' period. Diverged runs: dotted vertical lines in (a) and (b),
    an "x" near the top of (c)."""
    fig = _figure(17, 5)
    a, b, c = fig.subplots(1, 3)
    from quad_env.experiments.scenarios import study_periods

    periods = list(study_periods(settings))
    top = {}
    for disc, style in DISCRETIZATION_STYLE.items():
        for dist, fill in (("none", style["color"]), ("sine", "none")):
            runs = [runner[experiment.find(discretization=disc, disturbance=dist, dt=float(dt), x0=None)]
                    for dt in periods]
            ok = [r.summary["status"] == "ok" for r in runs]
            rmse = [max(r.summary["rmse_tail"], FLOOR) if k else np.nan for r, k in zip(runs, ok)]
            chat = [float(np.sum(r.summary["chattering"])) if k else np.nan for r, k in zip(runs, ok)]
            label = f"{disc}, δ = {'0' if dist == 'none' else '3 sin 3t'}"
            kw = dict(color=style["color"], marker=style["marker"], ls=style["ls"], mfc=fill, label=label)
            a.loglog(periods, rmse, **kw)
            if dist == "none":
                b.loglog(periods, chat, **kw)
            for dt, k in zip(periods, ok):
                if not k:
                    top.setdefault(dt, set()).add(disc)
    for ax in (a, b):
        for dt, discs in top.items():
            for disc in discs:
                ax.axvline(dt, color=DISCRETIZATION_STYLE[disc]["color"], ls=":", lw=1.5)
        ax.set_xlabel("control period dt [s]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    a.set_ylabel(f"tail RMSE ‖ε‖₂ (t ≥ {settings.tail:g} s)")
    a.set_title("(a) butterfly: tail RMSE (dotted: diverged)")
    b.set_ylabel("chattering index Σ_j TV(u_j)/s")
    b.set_title("(b) butterfly, δ = 0: chattering index")
    for disc, style in DISCRETIZATION_STYLE.items():
        times, marks = [], []
        for p in range(1, 5):
            r = runner[experiment.find(discretization=disc, label=f"ARPTNSMC, {disc}, Γ0^({p})")]
            t = r.summary["settling_time"] if r.summary["status"] == "ok" else None
            times.append(np.nan if t is None else t)
            marks.append(t is None)
        c.plot(range(1, 5), times, color=style["color"], marker=style["marker"], ls=style["ls"], label=disc)
        for p, failed in zip(range(1, 5), marks):
            if failed:
                c.plot(p, 2.4, marker="x", color=style["color"], markersize=11, mew=2.5)
    c.axhline(2.0, color="grey", lw=1.0, label="T_p = 2 s")
    c.set_ylim(0.0, 2.6)
    c.set_xticks([1, 2, 3, 4])
    c.set_xticklabels([f"Γ0^({p})" for p in range(1, 5)])
    c.set_ylabel("settling time [s] (x: diverged or never)")
    c.set_title(f"(c) Fig. 7's initial states at dt = {settings.dt:g} s")
    c.grid(True, alpha=0.3)
    c.legend(fontsize=8)
    fig.suptitle("The sampled ARPTNSMC: explicit (the continuous law held) against implicit discretisation")
    _save(fig, path)
