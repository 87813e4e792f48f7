"""``quadtrack montecarlo``: chunked Ray tasks over the vector env, identical results for any
number of workers and chunk size, the JSON's keys, bad input refused before anything starts.

Kept short: one-second episodes of the residual benchmark (100 control steps).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

ray = pytest.importorskip("ray")

from agents.evaluate import control_period, episode_metrics, run_episodes, zero_policy  # noqa: E402
from agents.montecarlo import chunk_bounds, fly_chunk, fly_zero_residual, make_chunk_env  # noqa: E402
from quad_env import cli  # noqa: E402

ENV = "QuadResidualBenchmark-v0"
SHORT = ["--env-kwargs", "duration=1.0"]
CONTROLLERS = ["arptnsmc", "cntsmc", "ftrznn"]


def run_cli(capsys, *argv):
    try:
        rc = cli.main(list(argv))
    except SystemExit as exc:
        rc = exc.code
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


def test_chunks_cover_the_episodes_once():
    assert chunk_bounds(10, 4) == [(0, 4), (4, 8), (8, 10)]
    assert chunk_bounds(3, 1024) == [(0, 3)]
    assert chunk_bounds(8, 4) == [(0, 4), (4, 8)]


def test_the_chunk_loop_records_what_evaluate_records():
    """fly_zero_residual's records are run_episodes's (the evaluation code path), and a chunk's
    metrics are agents.evaluate.episode_metrics of those records."""
    env = make_chunk_env(ENV, {"duration": 1.0}, "arptnsmc", 6)
    seeds = list(range(40, 46))
    lean, steps = fly_zero_residual(env, seeds)
    reference = run_episodes(env, seeds, zero_policy(env.action_space))
    assert steps == 100
    for a, b in zip(lean, reference):
        assert (a.seed, a.length, a.diverged, a.reward) == (b.seed, b.length, b.diverged, b.reward)
        np.testing.assert_array_equal(a.error, b.error)
        np.testing.assert_array_equal(a.control, b.control)
    dt = control_period(env)
    env.close()
    chunk = fly_chunk(ENV, {"duration": 1.0}, "arptnsmc", 40, 0, 6)
    for k, episode in enumerate(reference):
        expected = episode_metrics(episode, dt)
        assert chunk["rmse"][k] == expected["rmse"] and chunk["chattering"][k] == expected["chattering"]
    # a chunk starting later flies the same episodes: episode k is seeded seed + k
    later = fly_chunk(ENV, {"duration": 1.0}, "arptnsmc", 40, 3, 6)
    np.testing.assert_array_equal(later["rmse"], chunk["rmse"][3:])


def _study(capsys, tmp_path, name, *extra):
    out = tmp_path / name
    rc, stdout, err = run_cli(capsys, "montecarlo", "--controllers", *CONTROLLERS, "--episodes", "12", "--seed", "7",
                              "--out", str(out), *SHORT, "--json", *extra)
    assert rc == 0, err
    result = json.loads(stdout)
    assert json.loads((out / "montecarlo.json").read_text()) == result
    return out, result


@pytest.mark.slow
def test_same_controllers_block_for_any_workers_and_chunk(capsys, tmp_path):
    # 1 worker, one chunk: Ray started and shut down by the command itself
    out_a, a = _study(capsys, tmp_path, "a", "--workers", "1", "--chunk", "12", "--num-cpus", "2")
    assert not ray.is_initialized()
    assert {"episodes", "seed", "env", "controllers", "workers", "wall_seconds"} <= set(a)
    assert a["episodes"] == 12 and a["seed"] == 7 and a["env"] == ENV and a["workers"] == 1
    assert list(a["controllers"]) == CONTROLLERS
    for stats in a["controllers"].values():
        for key in ("rmse", "max_error", "chattering"):
            assert {"mean", "std", "ci95"} <= set(stats[key])
            lo, hi = stats[key]["ci95"]
            assert lo <= stats[key]["mean"] <= hi and stats[key]["std"] > 0
        assert 0.0 <= stats["diverged_share"] <= 1.0
    assert (out_a / "montecarlo.png").stat().st_size > 10_000
    rows = (out_a / "episodes.csv").read_text().splitlines()
    assert len(rows) == 1 + 12 * len(CONTROLLERS) and rows[1].startswith("arptnsmc,0,7,")
    # 2 workers and two other chunk sizes, on one Ray instance kept for both (left running by the command)
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False,
             object_store_memory=128 * 1024 * 1024)
    try:
        out_b, b = _study(capsys, tmp_path, "b", "--workers", "2", "--chunk", "5")
        out_c, c = _study(capsys, tmp_path, "c", "--workers", "2", "--chunk", "3", "--no-plot")
        assert ray.is_initialized()
        assert b["workers"] == 2 and b["chunks"] == 3 and c["chunks"] == 4
        assert a["controllers"] == b["controllers"] == c["controllers"]
        assert (out_a / "episodes.csv").read_text() == (out_b / "episodes.csv").read_text()
        # the comparison can fail: other seeds give other numbers
        _, d = _study(capsys, tmp_path, "d", "--workers", "2", "--chunk", "5", "--seed", "8", "--no-plot")
        assert d["controllers"] != a["controllers"]
    finally:
        ray.shutdown()


@pytest.fixture
def nothing_starts(monkeypatch):
    """Fail the test if Ray starts: bad input must be refused first."""
    def refuse(*args, **kwargs):
        raise AssertionError("Ray was started although the input was bad")

    monkeypatch.setattr(ray, "init", refuse)


BAD = {
    "unknown controller": ["--controllers", "pid"],
    "controller twice": ["--controllers", "cntsmc", "cntsmc"],
    "unreachable address": ["--address", "127.0.0.1:1"],
    "malformed address": ["--address", "somewhere"],
    "bad env keyword": ["--env-kwargs", "warp=9"],
    "env without expert": ["--env", "QuadTracking-v0"],
    "unknown env": ["--env", "NoSuchEnv-v0"],
    "expert in env kwargs": ["--env-kwargs", "expert=cntsmc"],
    "zero episodes": ["--episodes", "0"],
    "zero chunk": ["--chunk", "0"],
    "negative seed": ["--seed", "-1"],
}


def test_an_output_folder_that_cannot_be_made_is_refused_before_anything_starts(capsys, tmp_path, nothing_starts):
    blocked = tmp_path / "a-file"
    blocked.write_text("")
    for out, words in ((blocked / "mc", "cannot create folder"), (blocked, "exists and is not a folder")):
        rc, _, err = run_cli(capsys, "montecarlo", "--episodes", "4", "--seed", "0", "--out", str(out))
        assert rc == 2, err
        errors = [line for line in err.splitlines() if "error" in line]  # (and the first-compile notice, if any)
        assert errors == err.splitlines()[-1:] and "Traceback" not in err, err
        assert errors[0].startswith("quadtrack montecarlo: error: --out") and words in errors[0], err


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_one_line_exit_2_nothing_started(case, capsys, tmp_path, nothing_starts):
    out = tmp_path / "mc"
    argv = {"--episodes": "4", "--seed": "0", "--out": str(out)}
    extra = BAD[case]
    for flag in list(argv):
        if flag in extra:
            argv.pop(flag)
    rc, stdout, err = run_cli(capsys, "montecarlo", *[x for kv in argv.items() for x in kv], *extra)
    assert rc == 2
    assert err.count("\n") == 1 and err.startswith("quadtrack montecarlo: error:") and "Traceback" not in err
    assert not out.exists()
