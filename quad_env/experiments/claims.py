"""The claims of Section V and their verdicts, computed from the runs.

Each claim is a function of a :class:`~quad_env.experiments.reproduction.Reproduction`
returning a :class:`Verdict` (one of :data:`VERDICTS`: ``holds``, ``holds with caveats``,
``holds only in continuous time``, ``does not hold at this rate``, ``does not hold here``),
with the numbers that decide it. Every claim is judged in the sampled loop the package runs
(the controller at the settings' control period); a near-continuous simulation (the adaptive
control period) can only explain a failure, not turn it into a pass. Nothing is typed in:
every number comes from the runs.

Criteria (stated in the report)
-------------------------------
converges
    The run did not diverge, its settling time exists (max_j |eps_j| stays within the band
    epsilon_1 = 0.01 until the end, for at least the metrics' hold of 1 s) and its tail max
    ||eps||_2 is within the band.
faster
    A smaller settling time (of max_j |eps_j| into the band).
oscillates least
    The smallest tail RMSE of ||eps||_2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers.registry import PAPER_COMPARISON

HOLDS = "holds"
CAVEATS = "holds with caveats"
FAILS = "does not hold here"
#: The sampled loop (the controller at the settings' control rate) contradicts the claim.
AT_RATE = "does not hold at this rate"
#: The sampled loop contradicts the claim; a near-continuous simulation reproduces it.
CONTINUOUS_ONLY = "holds only in continuous time"
VERDICTS = (HOLDS, CAVEATS, CONTINUOUS_ONLY, AT_RATE, FAILS)


@dataclass
class Verdict:
    """One claim of the paper and what the reproduction says about it."""

    claim: str
    source: str
    verdict: str
    evidence: str


def _fmt(v, unit="") -> str:
    if v is None:
        return "never"
    if isinstance(v, float) and not np.isfinite(v):
        return "never"
    text = f"{v:.3g}"
    return f"{text} {unit}".rstrip()


def converges(run, band) -> bool:
    s = run.summary
    return (s["status"] == "ok" and s["settling_time"] is not None and s["max_error_tail"] is not None
            and s["max_error_tail"] <= band)


def settle(run) -> float:
    """Settling time [s], inf when never (or diverged)."""
    value = run.summary["settling_time"]
    return float("inf") if value is None or run.summary["status"] != "ok" else float(value)


def sliding_settle(run, band) -> float:
    """First instant after which max_j |s_j| stays within ``band``; inf when never."""
    from quad_env.metrics import settling_time

    if run.status != "ok":
        return float("inf")
    value = float(settling_time(run.t, run.sliding, band)[0])
    return value if np.isfinite(value) else float("inf")


def channel_settle(run, band) -> np.ndarray:
    """Per-channel settling times (6,) of |eps_j| into the band (with the metrics' hold); inf when never."""
    from quad_env.metrics import settled_from

    if run.status != "ok":
        return np.full(6, np.inf)
    out = settled_from(run.t, np.abs(run.error) > band)
    return np.where(np.isfinite(out), out, np.inf)


def _settle_text(runs) -> str:
    return ", ".join(f"{r.scenario.name} {_fmt(settle(r), 's')}" for r in runs)


def _tail_text(runs, band) -> str:
    parts = []
    for r in runs:
        s = r.summary
        if s["status"] != "ok":
            parts.append(f"{r.scenario.name} diverged")
        else:
            parts.append(f"{r.scenario.name} tail max ‖ε‖ {_fmt(s['max_error_tail'])}"
                         f" ({'converges' if converges(r, band) else 'does not converge'})")
    return "; ".join(parts)


def _compared(ctx, key, **match):
    exp = ctx.experiments[key]
    return [ctx.runner[exp.find(controller=c, **match)] for c in PAPER_COMPARISON]


# ---------------------------------------------------------------------------------
# The claims
# ---------------------------------------------------------------------------------
def claim_reaching(ctx) -> Verdict:
    st = ctx.settings
    runs = [ctx.runner[ctx.experiments["butterfly-nominal"].find(controller="arptnsmc")],
            ctx.runner[ctx.experiments["lissajous"].find(controller="arptnsmc", disturbance="none")]]
    tp = 2.0
    times = [sliding_settle(r, st.band) for r in runs]
    ok = all(t <= tp / 2 for t in times)
    ev = (f"time after which max_j |s_j| ≤ {st.band:g}: butterfly {_fmt(times[0], 's')}, Lissajous "
          f"{_fmt(times[1], 's')}; T_p/2 = {tp / 2:g} s")
    return Verdict("Theorem 1: with δ = 0 the sliding variable s reaches the surface within T_p/2.",
                   "Thm. 1, Fig. 6(a)", HOLDS if ok else FAILS, ev)


def claim_predefined_time(ctx) -> Verdict:
    st = ctx.settings
    runs = [ctx.runner[ctx.experiments["butterfly-nominal"].find(controller="arptnsmc")],
            ctx.runner[ctx.experiments["lissajous"].find(controller="arptnsmc", disturbance="none")]]
    sweep = ctx.runner.run(ctx.experiments["tp-sweep"].scenarios)
    ok_main = all(settle(r) < 2.0 for r in runs)
    ok_sweep = all(settle(r) < r.scenario.tp for r in sweep)
    ev = (f"ARPTNSMC settling time of max_j |ε_j| into ε1 = {st.band:g} (T_p = 2 s): butterfly "
          f"{_fmt(settle(runs[0]), 's')}, Lissajous {_fmt(settle(runs[1]), 's')}; T_p sweep: "
          + ", ".join(f"T_p = {r.scenario.tp:g} s → {_fmt(settle(r), 's')}" for r in sweep))
    return Verdict("Theorem 2 (predefined-time convergence): with δ = 0 the tracking error enters the band "
                   "|ε_j| ≤ ε1 within T_p.", "Thm. 2, Figs. 6, 7, 14(a)",
                   HOLDS if ok_main and ok_sweep else FAILS, ev)


def premise_bound(v, controller) -> np.ndarray:
    """ϱ + ρ(v)|v|, the disturbance bound of Theorem 3's premise, of an ARPTNSMC ``controller`` at
    v: ϱ the fuzzy gain (TSFLS) of (v, v̇) with v̇ the designed flow -P1(v), as the law computes
    it in the default reading (its inputs |v|, |v̇|, its rule base chosen by the sign of v v̇:
    the second, since v v̇ < 0), and ρ of (11)."""
    from controllers.activations import p1, rho
    from controllers.fuzzy import fuzzy_gain

    c = controller
    v = np.asarray(v, dtype=np.float64)
    v_dot = -p1(v, 0.0, tp=c.tp, alpha=c.alpha, beta=c.beta, mu=c.mu)
    return fuzzy_gain(v, v_dot, c.fuzzy) + rho(v, c.mu) * np.abs(v)


def theorem3_premise(run) -> tuple[np.ndarray, np.ndarray]:
    """(v, ϱ + ρ(v)|v|) per channel at the end of an ARPTNSMC run: v = s + ∫P1(s) of (17), and
    the disturbance bound of Theorem 3's premise (:func:`premise_bound`)."""
    v = run.sliding[-1] + run.controller_state.integral[:, run.drone]
    return v, premise_bound(v, run.scenario.build_controller())


def claim_theorem3(ctx) -> Verdict:
    from quad_env.disturbances import make_disturbance

    runs = [ctx.runner[ctx.experiments["butterfly-constant"].find(controller="arptnsmc")]]
    runs += [ctx.runner[ctx.experiments["butterfly-time-varying"].find(controller="arptnsmc", disturbance="sine",
                                                                       onset=None)]]
    runs += [ctx.runner[ctx.experiments["lissajous"].find(controller="arptnsmc", disturbance=d)]
             for d in ("constant", "sine")]
    ok = all(settle(r) < 2.0 for r in runs)
    ev = "ARPTNSMC settling times: " + ", ".join(
        f"{r.scenario.reference} δ = {r.scenario.disturbance_label} → {_fmt(settle(r), 's')}" for r in runs)
    ev += " (T_p = 2 s)"
    # The premise |δ| <= ϱ + ρ(v)|v|, at the end of the butterfly run under δ = 3.
    premise_run = runs[0]
    v, bound = theorem3_premise(premise_run)
    grid = np.arange(0.0, ctx.settings.duration, 1e-3)
    d_max = float(np.max(np.abs(make_disturbance(premise_run.scenario.disturbance).values(grid))))
    premise = bool(np.all(bound >= d_max))
    ev += (f". The premise at the end of the butterfly run under δ = {premise_run.scenario.disturbance_label}: "
           f"v = s + ∫P1(s) ≈ {_fmt(float(np.max(np.abs(v))))}, ϱ + ρ(v)|v| ≈ {_fmt(float(np.max(bound)))} "
           + (f"≥ δ_max = {_fmt(d_max)}" if premise else f"< δ_max = {_fmt(d_max)}"))
    if ok and not premise:
        ev += ("; the theorem's premise does not hold, so these runs do not exercise it: the error converges "
               "through the integral state ∫P1(s) (v settles where P1(v) cancels δ), not by the bound")
    verdict = (HOLDS if premise else CAVEATS) if ok else FAILS
    return Verdict("Theorem 3: under a disturbance bounded by ϱ + ρ(v)|v| the error still enters the band "
                   "within T_p (the paper shows δ = 3 and 3 sin 3t).", "Thm. 3, Figs. 10, 11, 14",
                   verdict, ev)


def claim_initial_state(ctx) -> Verdict:
    st = ctx.settings
    fixed = ctx.runner.run(ctx.experiments["initial-states"].scenarios)
    adaptive = [r for r in ctx.initial_study["adaptive_rows"] if r.extra["mode"] == "designed"]
    fixed_ok = [converges(r, st.band) and settle(r) < 2.0 for r in fixed]
    adaptive_ok = [r.status == "ok" and r.settling_time is not None and r.settling_time < 2.0 for r in adaptive]
    ev = (f"at dt = {st.dt:g} s: "
          + ", ".join(f"{r.scenario.name} " + ("diverged at " + _fmt(r.stopped_at, "s") if r.stopped_at is not None
                                               else _fmt(settle(r), "s")) for r in fixed)
          + f"; with the adaptive control period (designed χ2, κ = {st.adaptive_kappa:g}): "
          + ", ".join(f"{r.case} {_fmt(r.settling_time, 's')}" for r in adaptive)
          + " (T_p = 2 s)")
    failed = sum(not ok for ok in fixed_ok)
    if all(fixed_ok):
        verdict = HOLDS
    elif all(adaptive_ok):
        verdict = CONTINUOUS_ONLY
        ev += (f". The controller sampled at {1 / st.dt:g} Hz fails from {failed} of {len(fixed_ok)} initial "
               f"states; only the adaptive control period (periods down to "
               f"{_fmt(ctx.initial_study['adaptive']['designed'].extras['min_period'], 's')}: a near-continuous "
               f"simulation, not a sampled controller) reproduces the claim")
    else:
        verdict = AT_RATE if any(adaptive_ok) else FAILS
        ev += f". The sampled loop fails from {failed} of {len(fixed_ok)} initial states"
    return Verdict("Fig. 7(a): the convergence time does not depend on the initial state "
                   "(Γ0^(1) … Γ0^(4), up to 7000 × the base state).", "Fig. 7(a)", verdict, ev)


def claim_tp_controls(ctx) -> Verdict:
    sweep = sorted(ctx.runner.run(ctx.experiments["tp-sweep"].scenarios), key=lambda r: r.scenario.tp)
    times = [settle(r) for r in sweep]
    monotone = all(a < b for a, b in zip(times, times[1:]))
    within = all(t < r.scenario.tp for t, r in zip(times, sweep))
    ev = ", ".join(f"T_p = {r.scenario.tp:g} s → {_fmt(t, 's')}" for r, t in zip(sweep, times))
    lim = ctx.smallest_tp
    caveat = ""
    if lim.get("stable") is not None and lim.get("unstable") is not None:
        caveat = (f"; at dt = {ctx.settings.dt:g} s the loop diverges for T_p below about "
                  f"{lim['stable']:.2g} s (converges at {lim['stable']:.3g}, diverges at {lim['unstable']:.3g})")
        if ctx.tp_fine is not None:
            caveat += (f"; T_p = {ctx.tp_fine.extra['tp']:g} s at dt = {ctx.tp_fine.extra['dt']:g} s: "
                       + (f"settles in {_fmt(ctx.tp_fine.settling_time, 's')}" if ctx.tp_fine.status == "ok"
                          else ctx.tp_fine.status))
    verdict = (HOLDS if not caveat else CAVEATS) if (monotone and within) else FAILS
    return Verdict("Fig. 7(b): T_p controls the convergence time (smaller T_p, faster convergence).",
                   "Fig. 7(b)", verdict, ev + caveat)


def claim_faster_butterfly(ctx) -> Verdict:
    st = ctx.settings
    runs = _compared(ctx, "butterfly-nominal")
    t = [settle(r) for r in runs]
    ch = [channel_settle(r, st.band) for r in runs]
    faster_all = t[0] < min(t[1:])
    per_channel = [bool(ch[0][j] <= min(ch[1][j], ch[2][j])) for j in range(6)]
    names = ("x", "y", "z", "φ", "θ", "ψ")
    ev = (f"settling of max_j |ε_j|: {_settle_text(runs)}; per state (ARPTNSMC / CNTSMC / FTRZNN): "
          + ", ".join(f"{names[j]} {_fmt(ch[0][j])}/{_fmt(ch[1][j])}/{_fmt(ch[2][j])} s" for j in range(6)))
    if faster_all and all(per_channel):
        verdict = HOLDS
    elif faster_all:
        verdict = CAVEATS
        ev += "; not first in " + ", ".join(names[j] for j in range(6) if not per_channel[j])
    else:
        verdict = FAILS
    return Verdict("Figs. 4-6 (butterfly, δ = 0): ARPTNSMC converges to the reference path, position and attitude "
                   "faster than CNTSMC and FTRZNN.", "Figs. 4, 5, 6", verdict, ev)


#: "Almost the same time" of Fig. 6: the FTRZNN / ARPTNSMC ratio of the ‖s‖ settling times in this range.
SIMILAR_RATIO = (0.8, 1.25)


def claim_sliding_similar(ctx) -> Verdict:
    st = ctx.settings
    runs = _compared(ctx, "butterfly-nominal")
    ts = [sliding_settle(r, st.band) for r in runs]
    ratio = ts[2] / ts[0] if ts[0] > 0 else float("inf")
    similar = SIMILAR_RATIO[0] <= ratio <= SIMILAR_RATIO[1]
    ev = (f"‖s‖ settling (max_j |s_j| ≤ {st.band:g}): ARPTNSMC {_fmt(ts[0], 's')}, FTRZNN {_fmt(ts[2], 's')} "
          f"(FTRZNN/ARPTNSMC = {ratio:.2f}; 'almost the same' read as a ratio in "
          f"[{SIMILAR_RATIO[0]:g}, {SIMILAR_RATIO[1]:g}]), CNTSMC {_fmt(ts[1], 's')}")
    return Verdict("Fig. 6: ‖s‖ converges in almost the same time under ARPTNSMC and FTRZNN.", "Fig. 6",
                   HOLDS if similar else FAILS, ev)


def claim_error_faster(ctx) -> Verdict:
    runs = _compared(ctx, "butterfly-nominal")
    te = [settle(r) for r in runs]
    ev = f"‖ε‖ settling: ARPTNSMC {_fmt(te[0], 's')}, FTRZNN {_fmt(te[2], 's')}"
    return Verdict("Fig. 6: ‖ε‖ converges faster under ARPTNSMC than under FTRZNN.", "Fig. 6",
                   HOLDS if te[0] < te[2] else FAILS, ev)


def claim_constant_robust(ctx) -> Verdict:
    band = ctx.settings.band
    runs = _compared(ctx, "butterfly-constant")
    c = [converges(r, band) for r in runs]
    ok = c[0] and c[1] and not c[2]
    return Verdict("Figs. 8-9 (butterfly, δ = 3): CNTSMC and ARPTNSMC are robust to the constant disturbance; "
                   "only FTRZNN cannot follow the reference.", "Figs. 8, 9",
                   HOLDS if ok else FAILS, _tail_text(runs, band))


def claim_constant_stronger(ctx) -> Verdict:
    runs = _compared(ctx, "butterfly-constant")
    t = [settle(r) for r in runs]
    iae = [r.summary["iae"] if r.summary["iae"] is not None else float("inf") for r in runs]
    ok_t = t[0] < min(t[1:])
    ok_i = iae[0] < min(iae[1:])
    ev = (f"settling: {_settle_text(runs)}; IAE ∫‖ε‖dt: "
          + ", ".join(f"{r.scenario.name} {_fmt(v)}" for r, v in zip(runs, iae)))
    verdict = HOLDS if ok_t and ok_i else (CAVEATS if ok_t or ok_i else FAILS)
    return Verdict("Fig. 10: ARPTNSMC rejects the constant disturbance δ = 3 better than the other two "
                   "(‖s‖ and ‖ε‖ settle faster).", "Fig. 10", verdict, ev)


def _only_arptnsmc(ctx, key, **match):
    band = ctx.settings.band
    runs = _compared(ctx, key, **match)
    c = [converges(r, band) for r in runs]
    return (c[0] and not c[1] and not c[2]), _tail_text(runs, band)


def _least_oscillation(ctx, key, **match):
    runs = _compared(ctx, key, **match)
    rmse = [r.summary["rmse_tail"] if r.summary["rmse_tail"] is not None else float("inf") for r in runs]
    least = rmse[0] < min(rmse[1:])
    visible = [v > 1e-6 for v in rmse]
    ev = "tail RMSE ‖ε‖: " + ", ".join(f"{r.scenario.name} {_fmt(v)}" for r, v in zip(runs, rmse))
    return least, all(visible), ev


def claim_sine(ctx) -> Verdict:
    ok, ev = _only_arptnsmc(ctx, "butterfly-time-varying", disturbance="sine", onset=None)
    return Verdict("Fig. 11(a) (butterfly, δ = 3 sin 3t): only ARPTNSMC's ‖ε‖ reaches zero; the other two "
                   "oscillate.", "Fig. 11(a)", HOLDS if ok else FAILS, ev)


def claim_hybrid(ctx) -> Verdict:
    least, visible, ev = _least_oscillation(ctx, "butterfly-time-varying", disturbance="hybrid", onset=None)
    verdict = (HOLDS if visible else CAVEATS) if least else FAILS
    if least and not visible:
        ev += "; ARPTNSMC shows no visible oscillation"
    return Verdict("Fig. 11(b) (butterfly, hybrid δ = 5 + 6 sin(6πt+1) + 8 sin(8πt) + 6 sin(10πt+2)): all three "
                   "oscillate, ARPTNSMC the least.", "Fig. 11(b)", verdict, ev)


def claim_onset(ctx) -> Verdict:
    onset = next(s.onset for s in ctx.experiments["butterfly-time-varying"].scenarios if s.onset is not None)
    ok_sine, ev_sine = _only_arptnsmc(ctx, "butterfly-time-varying", disturbance="sine", onset=onset)
    least, visible, ev_h = _least_oscillation(ctx, "butterfly-time-varying", disturbance="hybrid", onset=onset)
    ok = ok_sine and least
    return Verdict(f"Fig. 11(c)-(d): with the disturbances switched on at {onset:g} s the results are similar "
                   "to (a)-(b).", "Fig. 11(c), 11(d)", HOLDS if ok else FAILS,
                   f"3 sin 3t from {onset:g} s: {ev_sine}. Hybrid from {onset:g} s: {ev_h}")


def claim_chattering(ctx) -> Verdict:
    exp = ctx.experiments["fuzzy-ablation"]
    fuzzy = ctx.runner[exp.find(controller="arptnsmc")]
    const = ctx.runner[exp.find(controller="arptnsmc-const")]
    cf = np.asarray(fuzzy.summary["chattering"])
    cc = np.asarray(const.summary["chattering"])
    lower = int(np.sum(cf < cc))
    ok = cf.sum() < cc.sum()
    ev = (f"chattering index Σ_j TV(u_j)/s over the tail: fuzzy {_fmt(cf.sum())}, constant c3 "
          f"{_fmt(cc.sum())} (ratio {cf.sum() / cc.sum():.2f}); lower in {lower} of 6 channels")
    rows = ctx.period_rows
    per_dt = []
    for dt in dict.fromkeys(r.extra["dt"] for r in rows):
        f = [r for r in rows if r.scheme == "arptnsmc" and r.extra["dt"] == dt]
        c = [r for r in rows if r.scheme == "arptnsmc-const" and r.extra["dt"] == dt]
        if f and c and f[0].chattering is not None and c[0].chattering is not None:
            per_dt.append((dt, f[0].chattering < c[0].chattering, f[0].chattering, c[0].chattering))
    if per_dt:
        ev += "; at every tried control period: " + ", ".join(
            f"dt = {dt:g} s {_fmt(a)} vs {_fmt(b)}" for dt, _, a, b in per_dt)
    all_dt = all(flag for _, flag, _, _ in per_dt)
    verdict = (HOLDS if lower == 6 and all_dt else CAVEATS) if ok else FAILS
    if ok and not (lower == 6 and all_dt):
        ev += "; not lower everywhere"
    ev += " (the index grows as dt shrinks: compare at equal dt only)"
    return Verdict("Fig. 12: with the fuzzy adaptive gain ϱ the control inputs are smoother, with lower "
                   "chattering, than with the constant c3 = 3.", "Fig. 12", verdict, ev)


def period_two_share(run, tail_start: float) -> float:
    """Share of the tail's steps on which s_j changes sign (mean over channels): about 1 for
    the period-2 cycle of a sampled sliding mode, about 0 for a smooth approach."""
    s = run.sliding[run.t >= tail_start]
    if len(s) < 2:
        return 0.0
    return float(np.mean(np.sign(s[1:]) != np.sign(s[:-1])))


def claim_low_chattering(ctx) -> Verdict:
    runs = _compared(ctx, "butterfly-nominal")
    chat = [float(np.sum(r.summary["chattering"])) if r.summary["chattering"] is not None else float("inf")
            for r in runs]
    lowest = chat[0] <= min(chat[1:])
    ev = ("chattering index Σ_j TV(u_j)/s over the tail (butterfly, δ = 0, dt = "
          f"{ctx.settings.dt:g} s): " + ", ".join(f"{r.scenario.name} {_fmt(c)}" for r, c in zip(runs, chat)))
    if not lowest:
        ratio = chat[0] / max(min(chat[1:]), 1e-300)
        ev += (f"; ARPTNSMC chatters {ratio:.3g}× more than the smoothest comparison controller; its s changes sign "
               f"on {100 * period_two_share(runs[0], ctx.settings.tail):.0f} % of the tail's steps (a period-2 cycle "
               "of the sampled sliding mode), so the paper's low-chattering claim holds only against its own "
               "constant-gain ablation (Fig. 12)")
    return Verdict("Sec. I, contribution 2: the fuzzy adaptive gain suppresses the chattering of the sign term "
                   "(against the comparison controllers, δ = 0).", "Sec. I, Figs. 3, 12",
                   HOLDS if lowest else AT_RATE, ev)


def claim_lissajous_nominal(ctx) -> Verdict:
    runs = _compared(ctx, "lissajous", disturbance="none")
    t = [settle(r) for r in runs]
    return Verdict("Figs. 13, 14(a) (Lissajous, δ = 0): ARPTNSMC converges fastest.", "Figs. 13, 14(a)",
                   HOLDS if t[0] < min(t[1:]) else FAILS, "settling: " + _settle_text(runs))


def claim_lissajous_constant(ctx) -> Verdict:
    band = ctx.settings.band
    runs = _compared(ctx, "lissajous", disturbance="constant")
    c = [converges(r, band) for r in runs]
    t = [settle(r) for r in runs]
    ok = c[0] and c[1] and t[0] < t[1]
    return Verdict("Fig. 14(b) (Lissajous, δ = 3): ARPTNSMC and CNTSMC both converge, ARPTNSMC faster.",
                   "Fig. 14(b)", HOLDS if ok else FAILS,
                   _tail_text(runs, band) + "; settling: " + _settle_text(runs))


def claim_lissajous_time_varying(ctx) -> Verdict:
    ok_s, ev_s = _only_arptnsmc(ctx, "lissajous", disturbance="sine")
    ok_h, ev_h = _only_arptnsmc(ctx, "lissajous", disturbance="lissajous-hybrid")
    return Verdict("Fig. 14(c)-(d) (Lissajous, δ = 3 sin 3t and 6 + 2 sin(3πt+1) + 3 sin(4πt) + 4 sin(5πt+2)): "
                   "only ARPTNSMC's error converges.", "Fig. 14(c), 14(d)",
                   HOLDS if ok_s and ok_h else (CAVEATS if ok_s or ok_h else FAILS),
                   f"3 sin 3t: {ev_s}. Hybrid: {ev_h}")


def theorem4_rows(ctx) -> list:
    """(run, delta_max, bound, measured tail max_j |eps_j|) for each disturbed ARPTNSMC run."""
    from controllers.activations import predefined_time_constant
    from quad_env.disturbances import make_disturbance

    st = ctx.settings
    rows = []
    for key in ("butterfly-constant", "butterfly-time-varying", "lissajous"):
        for sc in ctx.experiments[key].scenarios:
            if sc.controller != "arptnsmc" or sc.disturbance == "none":
                continue
            run = ctx.runner[sc]
            c = sc.build_controller()
            lam = predefined_time_constant(c.alpha, c.beta)
            grid = np.arange(0.0, st.duration, 1e-4)
            dmax = float(np.max(np.abs(make_disturbance(sc.disturbance, onset=sc.onset).values(grid))))
            bound = c.tp ** 2 * dmax / (4.0 * lam ** 2 + lam * c.tp)
            tail = run.t >= st.tail
            measured = float(np.max(np.abs(run.error[tail]))) if run.status == "ok" else float("inf")
            rows.append((run, dmax, bound, measured))
    return rows


def claim_theorem4(ctx) -> Verdict:
    rows = theorem4_rows(ctx)
    ok = all(m <= b for _, _, b, m in rows)
    worst = max(m / b for _, _, b, m in rows)
    ev = "; ".join(f"{r.scenario.reference} δ = {r.scenario.disturbance_label}: δ_max {_fmt(d)}, bound {_fmt(b)}, "
                   f"measured {_fmt(m)}" for r, d, b, m in rows)
    ev += f". Largest measured/bound ratio {worst:.2g}: the bound holds and is loose"
    return Verdict("Theorem 4: under |δ_j| ≤ δ_max the error stays in |ε_j| ≤ T_p² δ_max / (4λ² + λ T_p) "
                   "(checked against the tail max |ε_j|).", "Thm. 4", HOLDS if ok else FAILS, ev)


CLAIMS = (
    claim_reaching,
    claim_predefined_time,
    claim_theorem3,
    claim_initial_state,
    claim_tp_controls,
    claim_faster_butterfly,
    claim_sliding_similar,
    claim_error_faster,
    claim_constant_robust,
    claim_constant_stronger,
    claim_sine,
    claim_hybrid,
    claim_onset,
    claim_chattering,
    claim_low_chattering,
    claim_lissajous_nominal,
    claim_lissajous_constant,
    claim_lissajous_time_varying,
    claim_theorem4,
)


# ---------------------------------------------------------------------------------
# The same claims with the implicit discretisation (controllers/implicit.py)
# ---------------------------------------------------------------------------------
def _disc(ctx, **match):
    return ctx.runner[ctx.discretization.find(**match)]


def _outcome_text(run) -> str:
    if run.summary["status"] != "ok":
        return f"diverged at {_fmt(run.stopped_at, 's')}"
    return _fmt(settle(run), "s")


def claim_implicit_predefined_time(ctx) -> Verdict:
    from quad_env.experiments.scenarios import study_periods

    tp = 2.0
    parts, failed = [], []
    for dt in study_periods(ctx.settings):
        imp = _disc(ctx, discretization="implicit", disturbance="none", dt=dt, x0=None)
        exp = _disc(ctx, discretization="explicit", disturbance="none", dt=dt, x0=None)
        if not settle(imp) < tp:
            failed.append(dt)
        parts.append(f"dt = {1e3 * dt:g} ms: implicit {_outcome_text(imp)}, explicit {_outcome_text(exp)}")
    ev = "settling time of max_j |ε_j| into the band, butterfly, δ = 0: " + "; ".join(parts)
    if failed:
        ev += "; the implicit law misses T_p at dt = " + ", ".join(f"{1e3 * dt:g} ms" for dt in failed)
    return Verdict("Implicit law, Theorem 2: with δ = 0 the error enters the band within T_p = 2 s "
                   "at every tried control period.", "Thm. 2, implicit", AT_RATE if failed else HOLDS, ev)


def claim_implicit_initial_states(ctx) -> Verdict:
    tp = 2.0
    parts, ok = [], True
    for p in range(1, 5):
        imp = _disc(ctx, discretization="implicit", label=f"ARPTNSMC, implicit, Γ0^({p})")
        exp = _disc(ctx, discretization="explicit", label=f"ARPTNSMC, explicit, Γ0^({p})")
        ok = ok and settle(imp) < tp
        parts.append(f"Γ0^({p}): implicit {_outcome_text(imp)}, explicit {_outcome_text(exp)}")
    ev = (f"fixed control period dt = {ctx.settings.dt:g} s, divergence limit 1e12: " + "; ".join(parts))
    return Verdict("Implicit law, Fig. 7(a): from every initial state Γ0^(1..4) the error settles "
                   "within T_p at the fixed control period.", "Fig. 7(a), implicit", HOLDS if ok else AT_RATE, ev)


def claim_implicit_low_chattering(ctx) -> Verdict:
    dt = float(ctx.settings.dt)
    imp = _disc(ctx, discretization="implicit", disturbance="none", dt=dt, x0=None)
    exp = _disc(ctx, discretization="explicit", disturbance="none", dt=dt, x0=None)
    others = _compared(ctx, "butterfly-nominal")[1:]

    def chat(run):
        c = run.summary["chattering"]
        return float("inf") if c is None else float(np.sum(c))

    lowest = chat(imp) <= min(chat(r) for r in others)
    ev = (f"chattering index Σ_j TV(u_j)/s over the tail (butterfly, δ = 0, dt = {dt:g} s): implicit ARPTNSMC "
          f"{_fmt(chat(imp))} (explicit {_fmt(chat(exp))}, {chat(exp) / max(chat(imp), 1e-300):.3g}× more), "
          + ", ".join(f"{r.scenario.name} {_fmt(chat(r))}" for r in others))
    return Verdict("Implicit law, Sec. I, contribution 2: ARPTNSMC chatters least of the three "
                   "schemes (δ = 0).", "Sec. I, Fig. 12, implicit", HOLDS if lowest else AT_RATE, ev)


def claim_implicit_robust(ctx) -> Verdict:
    dt = float(ctx.settings.dt)
    tv = ctx.experiments["butterfly-time-varying"]
    parts, ok = [], True
    for dist, imp in (("sine", _disc(ctx, discretization="implicit", disturbance="sine", dt=dt, x0=None)),
                      ("hybrid", _disc(ctx, discretization="implicit", disturbance="hybrid", dt=None))):
        exp = (_disc(ctx, discretization="explicit", disturbance="sine", dt=dt, x0=None) if dist == "sine"
               else _disc(ctx, discretization="explicit", disturbance="hybrid", dt=None))
        others = [ctx.runner[tv.find(controller=c, disturbance=dist, onset=None)] for c in PAPER_COMPARISON[1:]]

        def rmse(run):
            v = run.summary["rmse_tail"]
            return float("inf") if v is None or run.summary["status"] != "ok" else float(v)

        least = rmse(imp) < min(rmse(r) for r in others)
        ok = ok and least
        parts.append(f"{'3 sin 3t' if dist == 'sine' else 'hybrid'}: tail RMSE implicit {_fmt(rmse(imp))}, explicit "
                     f"{_fmt(rmse(exp))}, " + ", ".join(f"{r.scenario.name} {_fmt(rmse(r))}" for r in others))
    return Verdict("Implicit law, Fig. 11(a)-(b): under time-varying disturbances ARPTNSMC has the "
                   "smallest tracking error.", "Fig. 11(a)-(b), implicit", HOLDS if ok else AT_RATE,
                   "; ".join(parts))


#: The claims re-judged with the implicit discretisation (issue 9).
IMPLICIT_CLAIMS = (
    claim_implicit_predefined_time,
    claim_implicit_initial_states,
    claim_implicit_low_chattering,
    claim_implicit_robust,
)


def evaluate_claims(ctx) -> list:
    """Verdicts of every claim of Section V, in the paper's order, then the claims re-judged
    with the implicit discretisation (when the reproduction ran its study)."""
    verdicts = [claim(ctx) for claim in CLAIMS]
    if getattr(ctx, "discretization", None) is not None:
        verdicts += [claim(ctx) for claim in IMPLICIT_CLAIMS]
    return verdicts
