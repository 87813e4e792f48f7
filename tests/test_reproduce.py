"""``quadtrack reproduce``: figures, report, verdicts, and agreement with ``quadtrack simulate``.

The end-to-end test runs ``quadtrack reproduce --quick`` once (in-process) into a temporary
folder and checks its products; it is marked ``slow`` (deselect with ``-m "not slow"``) but
runs by default. The small tests check the scenario data and the sampling finding on
their own.
"""

from __future__ import annotations

import json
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
    "Fig. 11(c)-(d)", "Fig. 12", "Figs. 13, 14(a)", "Fig. 14(b)", "Fig. 14(c)-(d)",
)
VERDICT_LINE = re.compile(r"^\d+\. \*\*(holds|holds with caveats|does not hold here)\*\* — (.*)$", re.M)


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
@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("reproduce")
    out = root / "figures"
    report = root / "RESULTS.md"
    status = main(["reproduce", "--quick", "--quiet", "--out", str(out), "--report", str(report)])
    return status, out, report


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
    from quad_env.experiments.claims import CLAIMS

    status, _, report = quick_run
    assert status == 0
    text = report.read_text(encoding="utf-8")
    verdicts = VERDICT_LINE.findall(text)
    assert len(verdicts) == len(CLAIMS)
    claims_text = "\n".join(claim for _, claim in verdicts)
    for marker in CLAIM_MARKERS:
        assert marker in claims_text, f"claim {marker!r} missing from the verdict list"
    assert "## Where sampling departs from the continuous-time claims" in text
    assert "## Choices on the paper's open points" in text
    for name in FIGURE_FILES:
        assert f"({'figures/' + name})" in text, f"report does not link {name}"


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
def test_report_states_a_checkable_command(quick_run):
    settings = ReproduceSettings.quick_settings()
    exp = next(e for e in paper_experiments(settings) if e.key == "butterfly-constant")
    _, _, report = quick_run
    assert exp.find(controller="arptnsmc").command_line(settings) in report.read_text(encoding="utf-8")
