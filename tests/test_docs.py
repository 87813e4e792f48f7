"""Numbers in the docs come from code: every generated block equals its renderer's output, and
the renderers can say what the data says (a target "Not met" included)."""

import copy

import numpy as np
import pytest

from quad_env import docblocks


def test_every_generated_block_matches_its_data():
    stale = docblocks.stale_blocks()
    assert not stale, f"regenerate with `python scripts/update_docs.py`: {stale}"


def test_blocks_are_found_and_replaced_in_markdown_and_docstrings():
    md = "a\n<!-- generated: x -->\nold\n<!-- end generated: x -->\nb\n"
    assert docblocks.read_block(md, "f.md", "x") == "old\n"
    assert docblocks.replace_block(md, "f.md", "x", "new\n") == md.replace("old", "new")
    py = '"""Doc.\n\n    .. generated: x\n    old\n    .. end generated: x\n"""\n'
    assert docblocks.replace_block(py, "f.py", "x", "one\n\ntwo\n") == py.replace("    old\n", "    one\n\n    two\n")
    with pytest.raises(ValueError, match="expected one generated block 'y'"):
        docblocks.read_block(md, "f.md", "y")


def test_each_block_file_has_its_markers():
    for block in docblocks.BLOCKS:
        docblocks.read_block((docblocks.ROOT / block.path).read_text(), block.path, block.name)


def _data(rmse, chattering, diverged=0.0, steps=200_000, wall=1200.0):
    def stat(mean):
        return {"mean": mean, "std": 0.1 * mean}

    expert = {"rmse": stat(0.002), "max_error": stat(0.004), "chattering": stat(80.0),
              "control_effort": stat(60.0), "diverged_share": 0.0}
    residual = {"rmse": stat(0.002 * (1 + rmse)), "max_error": stat(0.004), "chattering": stat(80.0 * (1 + chattering)),
                "control_effort": stat(40.0), "diverged_share": diverged}
    return {"steps": steps, "training": {"command": "quadtrack train ...", "total_steps": steps, "wall_clock_s": wall,
                                         "selected": "best"},
            "held_out_evaluation": {"command": "quadtrack evaluate ...", "seed": 1_000_000, "models": {},
                                    "result": {"episodes": 20, "policies": {"expert": expert, "residual": residual}}}}


@pytest.mark.parametrize("rmse, chattering, diverged, steps, wall, met", [
    (-0.10, -0.58, 0.0, 200_000, 1200.0, True),     # the chattering cut is enough
    (-0.30, +0.02, 0.0, 200_000, 1200.0, True),     # or the RMSE cut, when chattering is not worse by > 5 %
    (-0.10, -0.40, 0.0, 200_000, 1200.0, False),    # neither cut is large enough
    (+0.06, -0.60, 0.0, 200_000, 1200.0, False),    # RMSE worse by more than 5 %
    (-0.10, -0.60, 0.05, 200_000, 1200.0, False),   # more diverged episodes than the expert
    (-0.10, -0.60, 0.0, 300_000, 1200.0, False),    # over the step budget
    (-0.10, -0.60, 0.0, 200_000, 46 * 60.0, False),  # over the time budget
])
def test_the_residual_target_verdict_follows_the_numbers(rmse, chattering, diverged, steps, wall, met):
    from agents.rl_report import target_verdict

    ok, text = target_verdict(_data(rmse, chattering, diverged, steps, wall))
    assert ok is met
    assert text.startswith("**Met**" if met else "**Not met**")


def test_the_shipped_policy_json_has_the_blocks_the_commands_write():
    from agents.rl_report import shipped

    data = shipped()
    assert data["training"]["command"].startswith("quadtrack train ")
    block = data["held_out_evaluation"]
    assert block["command"].startswith("quadtrack evaluate ") and "--record" in block["command"]
    assert set(block["result"]["policies"]) >= {"expert", "residual"}
    assert copy.deepcopy(block["result"]["episodes"]) >= 20


def test_the_environment_keyword_table_lists_every_keyword():
    import re

    from quad_env.envs.core import KWARG_DOCS

    text = (docblocks.ROOT / "docs" / "ENVIRONMENTS.md").read_text()
    section = text[text.index("## Keyword arguments"):]
    section = section[:section.index("\n## ", 5)]
    documented = set(re.findall(r"^\| `([a-z_0-9]+)` \|", section, re.M))
    assert documented == set(KWARG_DOCS) | {"render_mode", "autoreset_mode"}


@pytest.mark.parametrize("kernel_shares, word", [((0.63, 0.68), "below"), ((0.65, 0.72), "at or above"),
                                                 ((0.74, 0.61), "below")])
def test_the_env_cost_verdict_follows_the_numbers(kernel_shares, word):
    """Judged on the benchmark's configuration (the last row here: 2 threads, 4096 drones), not
    on the best row."""
    from quad_env.benchmark import env_cost_verdict

    configs = [(1, 128), (2, 4096)]
    rows = [{"threads": t, "n": n, "closed_loop": 1e6, "env_kernel": share * 1e6}
            for (t, n), share in zip(configs, kernel_shares)]
    text = env_cost_verdict(rows)
    assert f"{min(kernel_shares):.2f}-{max(kernel_shares):.2f}" in text
    assert f"{kernel_shares[-1]:.2f} in the benchmark's configuration (2 threads, 4096 drones): {word} the 0.7" in text


def test_the_env_cost_verdict_names_one_share_when_the_rows_agree():
    from quad_env.benchmark import env_cost_verdict

    rows = [{"threads": t, "n": n, "closed_loop": 1e6, "env_kernel": 0.681e6} for t, n in [(1, 128), (2, 4096)]]
    text = env_cost_verdict(rows)
    assert "reaches 0.68 of the closed loop's rate, 0.68 in the benchmark's" in text and "0.68-0.68" not in text


def test_the_env_plan_table_names_the_faster_plan_from_the_numbers():
    from quad_env.benchmark import env_plan_table

    text = env_plan_table([{"n": 64, "serial": 0.8e6, "parallel": 0.4e6, "chosen": "serial"},
                           {"n": 4096, "serial": 2.0e6, "parallel": 3.0e6, "chosen": "serial"}], 5)
    assert "| 64 | 0.800 M | 0.400 M | serial, 2.00 x | serial |" in text
    assert "| 4096 | 2.000 M | 3.000 M | parallel, 1.50 x | serial |" in text  # (a wrong choice shows)
    assert "median of 5 rounds" in text and "thread pool" not in text
    text = env_plan_table([{"n": 1024, "serial": 2.0e6, "parallel": 2.5e6, "chosen": "parallel",
                            "pool": 2.2e6, "pool_ratio": 1.12}], 5)
    assert "| 1024 | 2.000 M | 2.500 M | parallel, 1.25 x | parallel | 2.200 M | 1.12 x |" in text


@pytest.mark.parametrize("judged_ns, words", [(530.0, "changes by +6% (within ±10%): at the judged size most"),
                                               (600.0, "rises by +20%: that much of it is bringing"),
                                               (400.0, "falls by -20%: the small batch's fixed costs")])
def test_the_env_kernel_cache_verdict_follows_the_numbers(judged_ns, words):
    """Against the largest N whose records fit in L2 (1024 x 400 B here, not 256), at the judged 4096."""
    from quad_env.benchmark import env_kernel_by_n_table

    rows = [{"n": n, "record_bytes_per_drone": 400.0, "ns_per_drone_step": ns, "rounds": [ns]}
            for n, ns in ((256, 900.0), (1024, 500.0), (4096, judged_ns))]
    text = env_kernel_by_n_table({"rows": rows, "start_step": 30, "l2_bytes": 512 << 10, "l3_bytes": 32 << 20}, 5)
    assert "| 1024 | 400 KB (400 B per drone) | 500 |" in text and "L2 512 KB per core, L3 32.0 MB" in text
    assert "From N = 1024, whose records (400 KB) fit in one core's L2, to the judged N = 4096 (1.6 MB)" in text
    assert words in text


def test_the_env_kernel_cache_verdict_pairs_the_rounds():
    """A slow moment in one round hits both of its figures, not the verdict: the median of the
    paired ratios (1.04, 1.05, 1.6), not the ratio of the medians (800 / 500)."""
    from quad_env.benchmark import env_kernel_by_n_table

    rows = [{"n": 256, "record_bytes_per_drone": 400.0, "ns_per_drone_step": 500.0, "rounds": [500.0, 1000.0, 500.0]},
            {"n": 4096, "record_bytes_per_drone": 400.0, "ns_per_drone_step": 800.0, "rounds": [520.0, 1050.0, 800.0]}]
    text = env_kernel_by_n_table({"rows": rows, "start_step": 30, "l2_bytes": 512 << 10}, 3)
    assert "changes by +5% (within ±10%)" in text


def test_the_env_kernel_cache_verdict_says_nothing_without_a_batch_within_l2():
    from quad_env.benchmark import env_kernel_by_n_table

    rows = [{"n": 4096, "record_bytes_per_drone": 1600.0, "ns_per_drone_step": 500.0, "rounds": [500.0]}]
    for l2 in (None, 1 << 20):  # (unknown, or 4096 x 1600 B does not fit)
        text = env_kernel_by_n_table({"rows": rows, "start_step": 30, "l2_bytes": l2}, 5)
        assert "| 4096 | 6.2 MB (1,600 B per drone) | 500 |" in text and "From N" not in text


def test_the_env_phase_table_lists_every_phase_and_the_closed_loop():
    from quad_env.benchmark import ENV_PHASES, env_phase_table

    ns = {name: 10.0 * (i + 1) for i, name in enumerate(ENV_PHASES)}
    ns["block"] = 500.0
    rows = [{"threads": 1, "n": 4096, "closed_loop": 2e6}, {"threads": 1, "n": 128, "closed_loop": 4e6},
            {"threads": 2, "n": 4096, "closed_loop": 8e6}]
    text = env_phase_table({"n": 128, "block": 32, "ns_per_drone_step": ns}, rows)
    for name, what in ENV_PHASES.items():
        assert f"| {what} | {ns[name]:.1f} |" in text
    parts = sum(v for k, v in ns.items() if k != "block")
    assert f"the phases sum to {parts:.0f}) | **500.0** |" in text
    assert "(1 thread, 128 drones, its blocks in the cache over the horizon) | 250.0 |" in text  # 1e9 / 4e6
    # the closed loop of the phases' N where it was measured
    text = env_phase_table({"n": 4096, "block": 128, "ns_per_drone_step": ns}, rows)
    assert "(1 thread, 4096 drones, its blocks in the cache over the horizon) | 500.0 |" in text  # 1e9 / 2e6
    # the profile within real steps (scripts/env_cost.py's phase_profile) says so
    text = env_phase_table({"n": 4096, "block": 128, "steps": 200, "method": "cycle counter within steps",
                            "ns_per_drone_step": ns}, rows)
    assert "within real steps: a vector env of 4096 drones (blocks of 128), zero residual, 200 steps" in text
    assert f"| **the whole step** (wall time; the phases sum to {parts:.0f}) | **500.0** |" in text


def test_the_clocked_kernel_that_env_cost_times_steps_as_the_environment_kernel():
    """scripts/env_cost.py times the phases through kernels.env_blocks with a clock: it must
    step the drones exactly as the environments' call of env_blocks without one does, and time
    every phase."""
    import warnings

    import gymnasium as gym

    from quad_env.envs.kernels import CLOCK_PHASES, env_blocks

    n, steps = 40, 12
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.5, 1.5, (steps, n, 6))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plain, clocked = (gym.make_vec("QuadTrackingResidual-v0", num_envs=n, sensor_noise=0.01,
                                       vectorization_mode="vector_entry_point") for _ in range(2))
    plain.reset(seed=3)
    clocked.reset(seed=3)
    batch = clocked.unwrapped.batch
    data = batch.thread_data(1)[0]
    clock = np.zeros(len(CLOCK_PHASES) + 1, dtype=np.uint64)
    reset, active = np.zeros(n, dtype=np.bool_), np.ones(n, dtype=np.bool_)
    for k in range(steps):
        plain.unwrapped.batch.step(actions[k])
        env_blocks(np.array([0, batch.n_blocks], dtype=np.int64), batch.block, reset, active, actions[k], clock,
                   data, 0)
    for a, b in zip(plain.unwrapped.batch.outputs, batch.outputs):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(plain.unwrapped.batch.x, batch.x)
    assert clock[:-1].min() > 0  # every phase was timed
    plain.close()
    clocked.close()


def test_env_cost_times_the_kernel_by_n_with_the_drones_records(monkeypatch):
    """scripts/env_cost.py's kernel_by_n, on small batches: a row per N with its rounds, the bytes
    of the drones' records (at least their state, measurement and observation), and the thread
    count put back."""
    import importlib.util

    import numba

    spec = importlib.util.spec_from_file_location("env_cost", docblocks.ROOT / "scripts" / "env_cost.py")
    env_cost = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(env_cost)
    monkeypatch.setattr(env_cost, "BY_N_SIZES", (16, 48))
    monkeypatch.setattr(env_cost, "BY_N_DRONE_STEPS", 1200)
    monkeypatch.setattr(env_cost, "BY_N_MAX_STEPS", 40)  # (16 drones: two episodes of 40 steps)
    threads = numba.get_num_threads()
    by_n = env_cost.kernel_by_n(2)
    assert numba.get_num_threads() == threads
    assert [row["n"] for row in by_n["rows"]] == [16, 48] and by_n["start_step"] == env_cost.BY_N_START
    for row in by_n["rows"]:
        assert len(row["rounds"]) == 2 and min(row["rounds"]) > 0
        assert row["ns_per_drone_step"] == np.median(row["rounds"])
        assert 2 * 12 * 8 + 45 * 4 < row["record_bytes_per_drone"] < 20_000


def test_env_cost_script_rejects_bad_repeats():
    import subprocess
    import sys

    run = subprocess.run([sys.executable, str(docblocks.ROOT / "scripts" / "env_cost.py"), "--repeats", "0"],
                         capture_output=True, text=True)
    assert run.returncode == 2
    assert run.stderr.strip() == "env_cost.py: --repeats must be at least 1"


def test_the_readme_examples_are_the_commands_their_blocks_ran():
    """The README's main command (its bash block) is the example whose output stands under it, and
    each readme-* block names the command of quad_env.examples.EXAMPLES it shows."""
    from quad_env.examples import EXAMPLES, EXAMPLES_DATA, command_line

    readme = (docblocks.ROOT / "README.md").read_text(encoding="utf-8")
    main = readme.index("<!-- generated: readme-main -->")
    assert readme[:main].rstrip().endswith(f"```bash\n{command_line('main')}\n```")
    runs = docblocks.data(EXAMPLES_DATA)["examples"]
    assert set(runs) == set(EXAMPLES)
    for name in EXAMPLES:
        block = docblocks.read_block(readme, "README.md", f"readme-{name}")
        assert runs[name]["output"].splitlines()[0][:60] in block
        if name != "main":
            assert f"$ {command_line(name)}\n" in block


def test_a_readme_example_run_for_another_command_is_refused(monkeypatch):
    from quad_env import examples

    monkeypatch.setitem(examples.EXAMPLES, "simulate", ("simulate", "--controller", "ftrznn"))
    with pytest.raises(ValueError, match="python scripts/readme_examples.py"):
        examples.readme_simulate()


def test_the_json_example_is_wrapped_without_losing_a_character():
    import json

    from quad_env.examples import JSON_WIDTH, _wrapped_json

    value = {"controller": "cntsmc", "chattering": [1.2023831058247698] * 9, "status": "ok", "x": None,
             "long_name_" * 3: 7.462556578560775e-08}
    text = _wrapped_json(json.dumps(value))
    assert max(len(line) for line in text.splitlines()) <= JSON_WIDTH and len(text.splitlines()) > 1
    assert json.loads(" ".join(text.splitlines())) == value
    spaced = {"description": "a string with spaces " * 8}  # (too wide, but never broken inside a string)
    assert _wrapped_json(json.dumps(spaced)) == json.dumps(spaced)


def test_the_readme_examples_script_saves_what_each_command_printed(monkeypatch, tmp_path, capsys):
    """scripts/readme_examples.py runs each example in its own process and saves its stdout; a
    command that fails stops it with exit status 1 and the command's stderr."""
    import importlib.util
    import json

    from quad_env import examples

    spec = importlib.util.spec_from_file_location("readme_examples", docblocks.ROOT / "scripts" / "readme_examples.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    monkeypatch.setattr(examples, "EXAMPLES", {"short": ("simulate", "--duration", "0.05", "--json")})
    out = tmp_path / "examples.json"
    assert script.main(["--out", str(out)]) == 0
    saved = json.loads(out.read_text())
    assert saved["examples"]["short"]["argv"] == ["simulate", "--duration", "0.05", "--json"]
    assert json.loads(saved["examples"]["short"]["output"])["duration"] == 0.05 and "date" in saved
    monkeypatch.setattr(examples, "EXAMPLES", {"bad": ("simulate", "--duration", "-1")})
    assert script.main(["--out", str(tmp_path / "bad.json")]) == 1
    assert "--duration must be a finite number > 0" in capsys.readouterr().err and not (tmp_path / "bad.json").exists()
