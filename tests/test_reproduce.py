"""``quadtrack reproduce``: figures, report, verdicts, and agreement with ``quadtrack simulate``.

The end-to-end test runs ``quadtrack reproduce --quick`` once (in-process) into a temporary
folder and checks its products; it is marked ``slow`` (deselect with ``-m "not slow"``) but
runs by default. The small tests check the scenario data and the sampling finding on
their own.
"""

from __future__ import annotations

import json
import os
import re

import numpy as np
import pytest

from quad_env.cli import main
from quad_env.experiments.figures import FIGURE_FILES
from quad_env.experiments.report import TABLE_COLUMNS, table_cells
from quad_env.experiments.scenarios import Scenario, fig7_initial_state, paper_experiments
from quad_env.experiments.settings import ReproduceSettings

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

#: A phrase of every claim of Section V that the verdict list must contain.
CLAIM_MARKERS = (
    "Theorem 1", "Theorem 2", "Theorem 3", "Theorem 4",
    "Fig. 7(a)", "Fig. 7(b)", "Figs. 4-6", "Fig. 6:", "Figs. 8-9", "Fig. 10", "Fig. 11(a)", "Fig. 11(b)",
    "Fig. 11(c)-(d)", "Fig. 12", "Figs. 13, 14(a)", "Fig. 14(b)", "Fig. 14(c)-(d)", "contribution 2",
)
VERDICT_LINE = re.compile(r"^\d+\. \*\*(holds|holds with caveats|holds only in continuous time|"
                          r"does not hold at this rate|does not hold here)\*\* — (.*)$", re.M)


# ---------------------------------------------------------------------------------
# Scenario data (fast)
# ---------------------------------------------------------------------------------
def test_fig7_initial_states_follow_the_printed_rule():
    assert fig7_initial_state(1)[:6] == pytest.approx((1.2, 0, 1.5, 0, -0.9, 0))
    assert fig7_initial_state(2)[:6] == pytest.approx((28, 0, 35, 0, -21, 0))
    assert fig7_initial_state(3)[:6] == pytest.approx((120, 0, 150, 0, -90, 0))
    assert fig7_initial_state(4)[:6] == pytest.approx((2800, 0, 3500, 0, -2100, 0))
    assert all(len(fig7_initial_state(p)) == 12 and fig7_initial_state(p)[6:] == (0.0,) * 6 for p in range(1, 5))


def test_every_experiment_of_section_v_is_defined():
    settings = ReproduceSettings.full()
    experiments = {e.key: e for e in paper_experiments(settings)}
    figures = " ".join(e.figures for e in experiments.values())
    for fig in ("4-6", "7(a)", "7(b)", "8-10", "11", "12", "13-14"):
        assert fig in figures
    assert len(experiments["butterfly-time-varying"].scenarios) == 12
    assert {s.disturbance for s in experiments["lissajous"].scenarios} == {"none", "constant", "sine",
                                                                         "lissajous-hybrid"}
    assert [s.tp for s in experiments["tp-sweep"].scenarios] == list(settings.tp_values)


def test_command_line_names_every_setting():
    settings = ReproduceSettings.quick_settings()
    argv = Scenario("arptnsmc-const", "lissajous", "sine", onset=2.0, c3=3.0).simulate_argv(settings)
    text = " ".join(argv)
    for part in ("--controller arptnsmc-const", "--trajectory lissajous", "--disturbance sine", "--onset 2",
                 "--c3 3", "--duration 6", "--dt 0.002", "--substeps 1", "--tail-start 3", "--band 0.01", "--json"):
        assert part in text


def test_adaptive_period_reproduces_what_the_fixed_period_loses():
    """Fig. 7's Gamma_0^(3) diverges at a fixed 1 ms period; the gain-limited period converges within T_p."""
    from controllers import ARPTNSMC
    from quad_env.experiments.sampling import LARGE_LIMIT, adaptive_run
    from quad_env.metrics import run_summary
    from quad_env.simulator import simulate

    x0 = np.asarray(fig7_initial_state(3))
    fixed = simulate(ARPTNSMC(derivative="designed"), "butterfly", None, x0, duration=2.5, dt=1e-3,
                     divergence_limit=LARGE_LIMIT)
    assert fixed.status[0] == "diverged"
    adaptive = adaptive_run(ARPTNSMC(derivative="designed"), "butterfly", None, x0, duration=2.5, dt=1e-3)
    summary = run_summary(adaptive)
    assert summary["status"] == "ok"
    assert summary["settling_time"] is not None and summary["settling_time"] < 2.0
    assert adaptive.extras["min_period"] < 1e-5
    assert adaptive.extras["control_steps"] < 2 * 2500  # a few hundred extra steps, not millions
    assert np.all(np.isfinite(adaptive.state))


# ---------------------------------------------------------------------------------
# End to end (quick run)
# ---------------------------------------------------------------------------------
class _Done:
    """What a stubbed reproduction returns (the command prints a summary of it)."""

    verdicts = ()
    figure_paths = ()
    timings = {"total": 0.0}


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    # Run from a folder of its own: with --out and no --report, the report goes into --out and
    # nothing is written to ./docs (only the plain `quadtrack reproduce` rewrites docs/).
    root = tmp_path_factory.mktemp("reproduce")
    out = root / "figures"
    cwd = os.getcwd()
    os.chdir(root)
    try:
        status = main(["reproduce", "--quick", "--quiet", "--out", "figures"])
    finally:
        os.chdir(cwd)
    assert not (root / "docs").exists()
    return status, out, out / "RESULTS.md"


def test_only_the_plain_reproduce_writes_docs(monkeypatch, tmp_path):
    from quad_env.commands import reproduce as command

    seen = {}
    monkeypatch.setattr("quad_env.experiments.reproduction.reproduce",
                        lambda settings, out, report, progress: seen.update(out=out, report=report) or _Done())
    monkeypatch.chdir(tmp_path)
    for argv, out, report in (
            ([], "docs/figures", "docs/RESULTS.md"),
            (["--quick"], command.QUICK_OUT, f"{command.QUICK_OUT}/RESULTS.md"),
            (["--out", "x"], "x", "x/RESULTS.md"),
            (["--quick", "--out", "x"], "x", "x/RESULTS.md"),
            (["--out", "x", "--report", "y/R.md"], "x", "y/R.md")):
        assert main(["reproduce", "--quiet", *argv]) == 0
        assert (seen["out"], seen["report"]) == (os.path.normpath(out), os.path.normpath(report)), argv


def test_reproduce_refuses_folders_it_cannot_write_before_it_runs(monkeypatch, tmp_path, capsys):
    def refuse(*args, **kwargs):
        raise AssertionError("the experiments ran although the output cannot be written")

    monkeypatch.setattr("quad_env.experiments.reproduction.reproduce", refuse)
    blocked = tmp_path / "a-file"
    blocked.write_text("")
    for argv, words in ((["--out", str(blocked / "figs")], "--out: cannot create folder"),
                        (["--out", str(blocked)], "--out: " + repr(str(blocked)) + " exists and is not a folder"),
                        (["--out", str(tmp_path / "ok"), "--report", str(blocked / "R.md")],
                         "--report: " + repr(str(blocked)) + " exists and is not a folder"),
                        (["--out", str(tmp_path / "ok"), "--report", str(tmp_path)], "--report: ")):
        assert main(["reproduce", "--quick", "--quiet", *argv]) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and words in err and "Traceback" not in err, (argv, err)


def _table_rows(text: str, heading: str) -> list:
    """Rows (lists of cells) of the first table after the heading that contains ``heading``."""
    start = next(i for i, line in enumerate(text.splitlines()) if line.startswith("### ") and heading in line)
    rows = []
    lines = text.splitlines()[start + 1:]
    in_table = False
    for line in lines:
        if line.startswith("|"):
            in_table = True
            rows.append([c.strip() for c in line.strip().strip("|").split("|")])
        elif in_table:
            break
        elif line.startswith("### "):
            break
    assert rows and rows[0] == list(TABLE_COLUMNS), f"no results table under {heading!r}"
    return rows[2:]


@pytest.mark.slow
def test_reproduce_quick_writes_every_figure(quick_run):
    import matplotlib.image as mpimg

    status, out, _ = quick_run
    assert status == 0
    for name in FIGURE_FILES:
        path = out / name
        assert path.is_file(), f"missing figure {name}"
        data = path.read_bytes()
        assert data.startswith(PNG_SIGNATURE) and len(data) > 10_000, name
        image = mpimg.imread(path)
        assert image.ndim == 3 and image.shape[0] >= 300 and image.shape[1] >= 600, name
        assert float(np.std(image[..., :3])) > 0.01, f"{name} is blank"


@pytest.mark.slow
def test_report_lists_every_claim_with_a_verdict(quick_run):
    from quad_env.experiments.claims import CLAIMS, IMPLICIT_CLAIMS

    status, _, report = quick_run
    assert status == 0
    text = report.read_text(encoding="utf-8")
    verdicts = VERDICT_LINE.findall(text)
    assert len(verdicts) == len(CLAIMS) + len(IMPLICIT_CLAIMS)
    claims_text = "\n".join(claim for _, claim in verdicts)
    for marker in CLAIM_MARKERS:
        assert marker in claims_text, f"claim {marker!r} missing from the verdict list"
    assert "## Where sampling departs from the continuous-time claims" in text
    assert "## Choices on the paper's open points" in text
    assert "## Explicit against implicit discretisation" in text
    for name in FIGURE_FILES:
        assert f"({name})" in text, f"report does not link {name}"


@pytest.mark.slow
def test_report_has_a_table_per_experiment(quick_run):
    _, _, report = quick_run
    text = report.read_text(encoding="utf-8")
    for exp in paper_experiments(ReproduceSettings.quick_settings()):
        rows = _table_rows(text, f"{exp.title} ({exp.figures})")
        assert len(rows) == len(exp.scenarios)
        assert [r[0] for r in rows] == [s.name for s in exp.scenarios]


@pytest.mark.slow
@pytest.mark.parametrize("key, match", [
    ("butterfly-constant", {"controller": "arptnsmc"}),
    ("butterfly-time-varying", {"controller": "cntsmc", "disturbance": "hybrid", "onset": 2.0}),
])
def test_table_row_equals_quadtrack_simulate_json(quick_run, capsys, key, match):
    settings = ReproduceSettings.quick_settings()
    exp = next(e for e in paper_experiments(settings) if e.key == key)
    scenario = exp.find(**match)
    _, _, report = quick_run
    text = report.read_text(encoding="utf-8")
    row = next(r for r in _table_rows(text, f"{exp.title} ({exp.figures})")
               if r[0] == scenario.name and r[1] == scenario.disturbance_label)

    capsys.readouterr()
    assert main(scenario.simulate_argv(settings)) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["dt"] == settings.dt and printed["duration"] == settings.duration
    expected = table_cells(printed)
    assert row[2:] == [expected[c] for c in TABLE_COLUMNS[2:]]


@pytest.mark.slow
@pytest.mark.parametrize("match", [{"discretization": "implicit", "disturbance": "none", "dt": 0.01},
                                   {"discretization": "explicit", "disturbance": "sine", "dt": 0.002}])
def test_discretization_row_equals_quadtrack_simulate_json(quick_run, capsys, match):
    from quad_env.experiments.report import _g
    from quad_env.experiments.scenarios import discretization_study

    settings = ReproduceSettings.quick_settings()
    scenario = discretization_study(settings).find(x0=None, **match)
    _, _, report = quick_run
    lines = report.read_text(encoding="utf-8").splitlines()
    start = lines.index("### Butterfly at each control period")
    table = [line for line in lines[start:start + 60] if line.startswith("| ")]
    rows = [[c.strip() for c in line.strip().strip("|").split("|")] for line in table[1:]]
    row = next(r for r in rows if r[0] == f"{1e3 * scenario.dt:g} ms" and r[2] == scenario.discretization)
    capsys.readouterr()
    assert main(scenario.simulate_argv(settings)) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["dt"] == scenario.dt and printed["discretization"] == scenario.discretization
    column = 4 if scenario.disturbance == "none" else 6
    assert row[column] == _g(printed["rmse_tail"], 3)


@pytest.mark.slow
def test_report_states_a_checkable_command(quick_run):
    settings = ReproduceSettings.quick_settings()
    exp = next(e for e in paper_experiments(settings) if e.key == "butterfly-constant")
    _, _, report = quick_run
    assert exp.find(controller="arptnsmc").command_line(settings) in report.read_text(encoding="utf-8")


@pytest.mark.slow
@pytest.mark.parametrize("marker, verdict, phrase", [
    # three of Fig. 7's four initial states diverge in the sampled loop; only the adaptive
    # period (a near-continuous simulation) reproduces the claim
    ("Fig. 7(a)", "holds only in continuous time", "near-continuous"),
    # 0.26 s against 0.41 s at 1 kHz: not "almost the same"
    ("Fig. 6: ‖s‖", "does not hold here", "FTRZNN/ARPTNSMC"),
    ("Fig. 6: ‖ε‖", "holds", "‖ε‖ settling"),
    # v ~ 0.16 where the bound ϱ + ρ(v)|v| ~ 0.47 < 3: the premise fails, the integral state converges
    ("Theorem 3", "holds with caveats", "premise does not hold"),
    # the period-2 cycle of s: hundreds of times CNTSMC's chattering
    ("Sec. I, contribution 2", "does not hold at this rate", "period-2"),
    # issue 9: the implicit law keeps what the sampled explicit law loses
    ("Implicit law, Theorem 2", "holds", "explicit diverged"),
    ("Implicit law, Fig. 7(a)", "holds", "Γ0^(4): implicit"),
    ("Implicit law, Sec. I, contribution 2", "holds", "CNTSMC"),
    ("Implicit law, Fig. 11(a)-(b)", "holds", "hybrid"),
])
def test_verdicts_follow_the_sampled_loop(quick_run, marker, verdict, phrase):
    _, _, report = quick_run
    text = report.read_text(encoding="utf-8")
    found = [(m.group(1), m.group(2) + text[m.end():].split("\n", 2)[1])  # the claim and its evidence line
             for m in VERDICT_LINE.finditer(text) if m.group(2).startswith(marker)]
    assert len(found) == 1, marker
    assert found[0][0] == verdict and phrase in found[0][1], found[0]


@pytest.mark.slow
def test_an_error_inside_the_band_only_at_the_end_has_not_settled(quick_run):
    # FTRZNN under 3 sin 3t oscillates through the band; the 1 s hold keeps it from "settling"
    # in the run's last samples (19.91 s of a 20 s run before the hold).
    settings = ReproduceSettings.quick_settings()
    exp = next(e for e in paper_experiments(settings) if e.key == "butterfly-time-varying")
    scenario = exp.find(controller="ftrznn", disturbance="sine", onset=None)
    _, _, report = quick_run
    row = next(r for r in _table_rows(report.read_text(encoding="utf-8"), f"{exp.title} ({exp.figures})")
               if r[0] == scenario.name and r[1] == scenario.disturbance_label)
    assert row[2] == "never", row


def test_theorem3_premise_bound_is_the_laws_fuzzy_gain_of_v():
    """The premise's ϱ is the TSFLS as the law evaluates it on (v, v̇ = -P1(v)): its rule base by
    the sign of v v̇ (the second here), not the first rule base that |v|, |v̇| would select."""
    from conftest import np_fuzzy_gain, np_p1, np_rho

    from controllers import ARPTNSMC
    from quad_env.experiments.claims import premise_bound

    c = ARPTNSMC()
    v = np.array([0.158, -0.158, 0.3, -1.5, 1e-3])
    got = premise_bound(v, c)
    v_dot = -np_p1(v, 0.0, c.tp, c.alpha, c.beta, c.mu)
    law = [np_fuzzy_gain(a, b, c.fuzzy) for a, b in zip(v, v_dot)]
    first_base = [np_fuzzy_gain(a, b, c.fuzzy, base=1) for a, b in zip(v, v_dot)]
    np.testing.assert_allclose(got, np.array(law) + np_rho(v, c.mu) * np.abs(v), rtol=1e-12)
    assert np.all(np.abs(got - (np.array(first_base) + np_rho(v, c.mu) * np.abs(v))) > 1e-6)
