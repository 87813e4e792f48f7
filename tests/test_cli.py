"""The ``quadtrack`` command: simulate, compare, bench; bad input exits 2 with one line."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import types

import numpy as np
import pytest

from quad_env import cli

SIMULATE_KEYS = {"controller", "trajectory", "disturbance", "dt", "duration", "diverged", "settling_time",
                 "rmse_tail", "max_error_tail", "iae", "itae", "control_effort", "chattering", "wall_seconds"}
PAPER_X0 = "-0.4 0 -0.5 0 0.3 0 -0.1 0 0.3 0 0.4 0"


def run_cli(capsys, *argv):
    """``quadtrack argv`` in-process: (exit status, stdout, stderr)."""
    try:
        rc = cli.main(list(argv))
    except SystemExit as exc:  # argparse errors exit through the parser
        rc = exc.code
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


@pytest.fixture
def no_run(monkeypatch):
    """Fail the test if a simulation starts: bad input must be refused before the run."""
    import quad_env.simulator

    def refuse(*args, **kwargs):
        raise AssertionError("the simulation ran although the input was bad")

    monkeypatch.setattr(quad_env.simulator, "simulate", refuse)


BAD_SIMULATE = {
    "unknown controller": ["--controller", "pid"],
    "unknown trajectory": ["--trajectory", "spiral"],
    "x0 with NaN": ["--x0", "-0.4 0 -0.5 0 0.3 nan -0.1 0 0.3 0 0.4 0"],
    "x0 with inf": ["--x0", "-0.4 0 -0.5 0 0.3 inf -0.1 0 0.3 0 0.4 0"],
    "x0 too short": ["--x0", "-0.4 0 -0.5 0 0.3 0 -0.1 0 0.3 0 0.4"],
    "x0 too long": ["--x0", PAPER_X0 + " 0"],
    "x0 not numbers": ["--x0", "-0.4 0 -0.5 0 0.3 zero -0.1 0 0.3 0 0.4 0"],
    "x0 order": ["--x0-order", "sideways"],
    "dt zero": ["--dt", "0"],
    "dt negative": ["--dt", "-0.001"],
    "dt nan": ["--dt", "nan"],
    "dt not a number": ["--dt", "fast"],
    "duration zero": ["--duration", "0"],
    "duration one step": ["--duration", "0.001"],
    "substeps zero": ["--substeps", "0"],
    "tp zero": ["--tp", "0"],
    "tp negative": ["--tp", "-2"],
    "tp on cntsmc": ["--controller", "cntsmc", "--tp", "2"],
    "c3 negative": ["--controller", "arptnsmc-const", "--c3", "-1"],
    "c3 on arptnsmc": ["--c3", "3"],
    "refused expression": ["--disturbance", "__import__('os').system('echo hi')"],
    "refused attribute": ["--disturbance", "t.real"],
    "unknown function": ["--disturbance", "3*foo(t)"],
    "unbalanced": ["--disturbance", "3*sin(3*t"],
    "negative onset": ["--disturbance", "3", "--onset", "-1"],
    "tail after end": ["--duration", "2", "--tail-start", "2.5"],
    "band zero": ["--band", "0"],
    "save to missing folder": ["--save", "/nonexistent-folder-xyz/run.npz"],
    "plot to missing folder": ["--plot", "/nonexistent-folder-xyz/run.png"],
    "plot unknown format": ["--plot", "{tmp}/run.notanimage"],
    "save to a folder": ["--save", "{tmp}"],
    "plot to a folder": ["--plot", "{tmp}"],
    # an expression of t that is not finite on the run's time grid (it was parsed, then the
    # run's table raised with a traceback)
    "expression infinite at t = 0": ["--disturbance", "1/t"],
    "expression infinite at t = 0 (log)": ["--disturbance", "log(t)"],
    "expression overflows at t = 1": ["--disturbance", "floor(t)*1e308*10"],
    "expression infinite on one channel": ["--disturbance", "[sin(t), 0, 0, 0, 0, 1/t]"],
    "tail after the last instant": ["--duration", "0.5", "--tail-start", "0.4995"],
    "thrust-to-weight inf": ["--dynamics", "rotors", "--dt", "0.002", "--thrust-to-weight", "inf"],
    "save to an empty name": ["--save", ""],  # (was taken as no --save: the run went ahead)
    "plot to an empty name": ["--plot", ""],
    "plot to a folder named as its png": ["--plot", "{tmp}/figure"],  # (writes figure.png: a folder here)
}


@pytest.mark.parametrize("case", sorted(BAD_SIMULATE))
def test_simulate_bad_input_exits_2_with_one_line(case, capsys, no_run, tmp_path):
    (tmp_path / "figure.png").mkdir()
    argv = [a.replace("{tmp}", str(tmp_path)) for a in BAD_SIMULATE[case]]
    rc, out, err = run_cli(capsys, "simulate", "--duration", "1", *argv)
    assert rc == 2, (case, out, err)
    assert "Traceback" not in err and "Traceback" not in out
    lines = err.strip().splitlines()
    assert len(lines) == 1, (case, err)
    assert "error" in lines[0]


def test_check_before_run_leaves_no_file_behind(capsys, no_run, tmp_path):
    target = tmp_path / "run.npz"
    rc, _, err = run_cli(capsys, "simulate", "--dt", "0", "--save", str(target))
    assert rc == 2 and not target.exists()
    # a writable path with a later error: the probe file is removed again
    rc, _, err = run_cli(capsys, "simulate", "--tp", "-1", "--controller", "arptnsmc", "--save", str(target))
    assert rc == 2 and not target.exists()


@pytest.mark.parametrize("argv", [["--trajectory", "nowhere"], ["--disturbance", "import os"], ["--dt", "-1"],
                                  ["--out", "/nonexistent-folder-xyz/fig.png"], ["--controllers", "pid"],
                                  ["--out", ""], ["--disturbance", "1/t"]])
def test_compare_bad_input_exits_2(argv, capsys, no_run):
    rc, out, err = run_cli(capsys, "compare", "--duration", "1", *argv)
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_a_controller_of_the_other_plant_is_refused_in_the_words_of_the_flag_that_named_it(capsys, no_run):
    rc, _, err = run_cli(capsys, "compare", "--duration", "1", "--controllers", "arptnsmc", "geometric")
    assert rc == 2 and err.count("\n") == 1
    assert "--controllers geometric runs on --dynamics rotors only, not paper" in err, err  # (it said --controller)
    rc, _, err = run_cli(capsys, "simulate", "--duration", "1", "--controller", "geometric")
    assert rc == 2 and "--controller geometric runs on --dynamics rotors only, not paper" in err, err


def test_simulate_json_has_all_keys(capsys):
    rc, out, err = run_cli(capsys, "simulate", "--controller", "arptnsmc", "--trajectory", "butterfly",
                           "--disturbance", "3*sin(3*t)", "--duration", "3", "--tp", "1", "--json")
    assert rc == 0, err
    lines = out.strip().splitlines()
    assert len(lines) == 1
    data = json.loads(lines[0])
    assert SIMULATE_KEYS <= set(data)
    assert data["controller"] == "arptnsmc" and data["trajectory"] == "butterfly"
    assert data["dt"] == 0.001 and data["duration"] == 3.0
    assert data["diverged"] is False
    assert len(data["chattering"]) == 6
    assert 0 < data["settling_time"] < 1.0  # T_p = 1
    assert data["wall_seconds"] >= 0


def test_simulate_json_matches_run_summary(capsys):
    from controllers import CNTSMC
    from quad_env.metrics import run_summary
    from quad_env.simulator import simulate

    rc, out, _ = run_cli(capsys, "simulate", "--controller", "cntsmc", "--disturbance", "3", "--duration", "2",
                         "--tail-start", "1.5", "--json")
    data = json.loads(out)
    want = run_summary(simulate(CNTSMC(), "butterfly", 3, duration=2.0, dt=1e-3), tail_start=1.5)
    for key in ("settling_time", "rmse_tail", "max_error_tail", "iae", "itae", "control_effort", "chattering"):
        assert data[key] == want[key], key


def test_simulate_x0_orders_agree(capsys):
    grouped = "-0.4 -0.5 0.3 -0.1 0.3 0.4 0 0 0 0 0 0"
    outs = []
    for argv in (["--x0", PAPER_X0], ["--x0", grouped, "--x0-order", "grouped"], [], ["--x0", *PAPER_X0.split()]):
        rc, out, err = run_cli(capsys, "simulate", "--duration", "1", "--json", *argv)
        assert rc == 0, err
        data = json.loads(out)
        outs.append((data["iae"], data["control_effort"]))
    assert outs[0] == outs[1] == outs[2] == outs[3]


def test_simulate_diverged_run_reports_it(capsys):
    x0 = " ".join(str(v) for v in 7000 * np.array([0.4, 0, 0.5, 0, -0.3, 0, 0, 0, 0, 0, 0, 0]))
    rc, out, err = run_cli(capsys, "simulate", "--x0", x0, "--dt", "0.01", "--duration", "2", "--json")
    assert rc == 0, err
    data = json.loads(out)
    assert data["diverged"] is True and data["status"] == "diverged"
    assert data["rmse_tail"] is None and data["settling_time"] is None


def test_simulate_table_save_and_plot(capsys, tmp_path):
    save, plot = tmp_path / "run.npz", tmp_path / "run.png"
    rc, out, err = run_cli(capsys, "simulate", "--controller", "arptnsmc-const", "--c3", "2", "--duration", "2",
                           "--save", str(save), "--plot", str(plot))
    assert rc == 0, err
    assert "settling time" in out and "ARPTNSMC" in out
    with np.load(save) as data:
        assert data["state"].shape == (2000, 1, 12)
        assert data["control"].shape == (2000, 1, 6)
        assert np.all(np.isfinite(data["state"]))
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert plot.stat().st_size > 10_000


def test_simulate_save_keeps_the_exact_file_name(capsys, tmp_path):
    target = tmp_path / "records.bin"
    rc, _, err = run_cli(capsys, "simulate", "--duration", "0.5", "--save", str(target))
    assert rc == 0, err
    assert target.exists() and not (tmp_path / "records.bin.npz").exists()


def test_a_figure_name_without_an_extension_is_written_as_the_png_it_says(capsys, tmp_path):
    # (matplotlib adds ".png" to such a name: the check and the message named the other path)
    target = tmp_path / "figure"
    rc, out, err = run_cli(capsys, "simulate", "--duration", "0.5", "--plot", str(target))
    assert rc == 0, err
    assert (tmp_path / "figure.png").exists() and not target.exists()
    assert f"figure written to {target}.png" in out


def test_compare_reports_the_duration_and_tail_it_ran(capsys):
    # --duration 0.0035 at dt 1 ms runs 4 control periods (as simulate does): 0.004 s, tail from 0.002 s
    rc, out, err = run_cli(capsys, "compare", "--duration", "0.0035", "--controllers", "cntsmc", "--json")
    assert rc == 0, err
    data = json.loads(out)
    assert data["duration"] == pytest.approx(0.004) and data["tail_start"] == pytest.approx(0.002)


def test_compare_table_json_and_figure(capsys, tmp_path):
    fig = tmp_path / "fig.png"
    rc, out, err = run_cli(capsys, "compare", "--trajectory", "butterfly", "--disturbance", "3", "--duration", "3",
                           "--out", str(fig), "--json")
    assert rc == 0, err
    data = json.loads(out)
    assert list(data["controllers"]) == ["arptnsmc", "cntsmc", "ftrznn"]
    for summary in data["controllers"].values():
        assert {"settling_time", "rmse_tail", "chattering", "diverged"} <= set(summary)
    assert data["controllers"]["ftrznn"]["rmse_tail"] > data["controllers"]["cntsmc"]["rmse_tail"]
    assert fig.read_bytes()[:4] == b"\x89PNG"
    rc, out, err = run_cli(capsys, "compare", "--duration", "1")
    assert rc == 0 and "ARPTNSMC" in out and "CNTSMC" in out and "FTRZNN" in out


def test_output_folders_are_made_or_refused_with_one_line(tmp_path, monkeypatch):
    """The folder check of the commands that write into a folder (train, sweep, montecarlo,
    reproduce): a missing folder is made, empty; a file, a path through a file, an empty name
    and a folder that cannot be written in are refused with the option's name."""
    from quad_env.commands import simulate

    made = tmp_path / "a" / "b"
    assert simulate.check_output_folder(made, "--out") == str(made)
    assert made.is_dir() and list(made.iterdir()) == []  # (the write probe removed again)
    blocked = tmp_path / "a-file"
    blocked.write_text("")
    for path, words in ((blocked, "exists and is not a folder"), (blocked / "run", "cannot create folder"),
                        (" ", "empty folder name")):
        with pytest.raises(cli.UserError, match=words) as caught:
            simulate.check_output_folder(path, "--out")
        assert str(caught.value).startswith("--out: ") and "\n" not in str(caught.value)

    def no_write(*args, **kwargs):  # (file permissions do not stop root, which CI may run as)
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(simulate, "open", no_write, raising=False)
    with pytest.raises(cli.UserError, match=r"cannot write in folder .* \(Permission denied\)"):
        simulate.check_output_folder(made, "--out")


def test_commands_refuse_an_empty_output_name_before_they_start(capsys, monkeypatch, tmp_path):
    """An empty --save/--out/--report was read as "not given": the run went ahead writing
    nothing, or (reproduce --report, sweep --out) wrote into the current folder; train and
    montecarlo refused it only after making environments to check the run with."""
    import agents.montecarlo
    import agents.train
    import quad_env.benchmark

    def refuse(*args, **kwargs):
        raise AssertionError("the command started although its output name was empty")

    monkeypatch.setattr(quad_env.benchmark, "run_benchmarks", refuse)
    monkeypatch.setattr(agents.train, "check_run", refuse)  # (it makes an environment: on a cold cache, a compile)
    monkeypatch.setattr(agents.montecarlo, "make_chunk_env", refuse)  # (montecarlo's check of each controller)
    monkeypatch.chdir(tmp_path)
    for argv, option in ((["bench", "--quick", "--save", ""], "--save"),
                         (["reproduce", "--quick", "--report", ""], "--report"),
                         (["sweep", "--out", "", "--seeds", "0", "--timesteps", "100"], "--out"),
                         (["train", "--out", "", "--timesteps", "100", "--no-progress"], "--out"),
                         (["montecarlo", "--out", "", "--episodes", "2", "--seed", "0"], "--out")):
        rc, out, err = run_cli(capsys, *argv)
        assert rc == 2 and err.count("\n") == 1 and f"error: {option}: empty" in err, (argv, err)
    assert list(tmp_path.iterdir()) == []  # nothing written, no folder made


def test_refused_input_leaves_no_folder_of_another_option_behind(capsys, tmp_path):
    """reproduce made --out's folder, then refused --report; montecarlo made --out and started
    Ray, then refused --threads beyond the local CPUs."""
    rc, _, err = run_cli(capsys, "reproduce", "--quick", "--out", str(tmp_path / "new" / "figures"),
                         "--report", "/proc/report.md")
    assert rc == 2 and "--report" in err and not (tmp_path / "new").exists()
    pytest.importorskip("ray")
    rc, _, err = run_cli(capsys, "montecarlo", "--threads", "4096", "--episodes", "4", "--seed", "0",
                         "--out", str(tmp_path / "mc"))
    assert rc == 2 and "--threads 4096 is more than the" in err and not (tmp_path / "mc").exists()


def test_simulate_refuses_one_file_for_both_the_records_and_the_figure(capsys, tmp_path):
    """--save run.png --plot run.png wrote the records, then the figure over them."""
    target = tmp_path / "run.png"
    rc, out, err = run_cli(capsys, "simulate", "--duration", "0.01", "--save", str(target), "--plot", str(target))
    assert rc == 2 and err.count("\n") == 1 and "--save and --plot name the same file" in err, err
    assert not target.exists()


def test_bench_refuses_a_save_path_it_cannot_write_before_it_measures(capsys, monkeypatch, tmp_path):
    import quad_env.benchmark

    def refuse(*args, **kwargs):
        raise AssertionError("the benchmark ran although --save cannot be written")

    monkeypatch.setattr(quad_env.benchmark, "run_benchmarks", refuse)
    blocked = tmp_path / "a-file"
    blocked.write_text("")
    for target, words in ((blocked / "bench.json", "is not a folder"), (tmp_path / "none" / "bench.json",
                                                                        "does not exist"), (tmp_path, "is a folder")):
        rc, out, err = run_cli(capsys, "bench", "--quick", "--save", str(target))
        assert rc == 2 and err.count("\n") == 1 and err.startswith("quadtrack bench: error: --save"), err
        assert words in err and "Traceback" not in err


def test_bench_merges_env_results(capsys, monkeypatch):
    import quad_env.benchmark

    fake = {"single_drone_steps_per_s": 1.0e6, "batch": [{"n": 64, "drone_steps_per_s": 2.0e6}],
            "peak_memory_mb": 100.0, "threads": 2, "loop": "test", "quick": True}
    monkeypatch.setattr(quad_env.benchmark, "run_benchmarks", lambda quick=False, peer=None: dict(fake))
    env = types.ModuleType("quad_env.envs.benchmark")
    env.run_env_benchmarks = lambda quick: {"env_steps_per_s": 5.0e4,
                                            "vector_env": [{"n": 4096, "drone_steps_per_s": 3.0e6}]}
    monkeypatch.setitem(sys.modules, "quad_env.envs.benchmark", env)
    rc, out, _ = run_cli(capsys, "bench", "--quick", "--json")
    data = json.loads(out)
    assert data["single_drone_steps_per_s"] == 1.0e6 and data["env_steps_per_s"] == 5.0e4
    assert data["vector_env"][0]["n"] == 4096
    rc, out, _ = run_cli(capsys, "bench", "--quick")
    assert "4096" in out and "gymnasium env" in out and "peak memory" in out
    # without the env module the keys are simply absent
    monkeypatch.setitem(sys.modules, "quad_env.envs.benchmark", None)  # import raises ImportError
    rc, out, _ = run_cli(capsys, "bench", "--quick", "--json")
    assert rc == 0 and "env_steps_per_s" not in json.loads(out)


def test_machine_facts_name_the_vector_instructions_the_kernels_are_compiled_for(capsys, monkeypatch):
    """The runs' JSON says which vector instructions the CPU has (numba compiles the kernels for
    them, and the numbers depend on it: docs/PERFORMANCE.md), and the tables name them."""
    import quad_env.benchmark
    from quad_env.benchmark import machine_facts, machine_label

    facts = machine_facts()
    try:
        flags = next(line for line in open("/proc/cpuinfo", encoding="utf-8") if line.startswith("flags")).split()
    except (OSError, StopIteration):
        flags = []
    expected = "AVX-512" if "avx512f" in flags else "AVX2" if "avx2" in flags else "AVX" if "avx" in flags else None
    assert facts.get("vector_isa") == expected
    assert machine_label({"machine": "AMD EPYC", "vector_isa": "AVX2"}) == "AMD EPYC (AVX2)"
    assert machine_label({"machine": "AMD EPYC"}) == "AMD EPYC"  # the data of earlier runs
    assert machine_label({"machine": "AMD EPYC", "vector_isa": "AVX2", "cpu_family": 23, "cpu_model": 1}) == \
        "AMD EPYC (AVX2, family 23 model 1)"
    try:
        info = {line.split(":", 1)[0].strip(): line.split(":", 1)[1].strip()
                for line in open("/proc/cpuinfo", encoding="utf-8") if ":" in line}
    except OSError:
        info = {}
    if info.get("cpu family", "").isdigit() and info.get("model", "").isdigit():
        assert (facts["cpu_family"], facts["cpu_model"]) == (int(info["cpu family"]), int(info["model"]))
    fake = {"single_drone_steps_per_s": 1.0e6, "batch": [{"n": 64, "drone_steps_per_s": 2.0e6}],
            "peak_memory_mb": 100.0, "threads": 2, "loop": "test", "quick": True}
    monkeypatch.setattr(quad_env.benchmark, "run_benchmarks", lambda quick=False, peer=None: dict(fake))
    monkeypatch.setitem(sys.modules, "quad_env.envs.benchmark", None)
    monkeypatch.setattr(quad_env.benchmark, "machine_facts",
                        lambda: {"machine": "CPU X", "vector_isa": "AVX2", "cpus": 2})
    rc, out, _ = run_cli(capsys, "bench", "--quick")
    assert rc == 0 and "CPU X (AVX2)" in out


def test_bench_measures_the_peer_in_the_same_run_and_the_readme_table_judges_it(capsys, monkeypatch, tmp_path):
    import quad_env.benchmark
    import quad_env.docblocks

    fake = {"single_drone_steps_per_s": 3.0e5, "batch": [{"n": 1024, "drone_steps_per_s": 4.0e6},
                                                          {"n": 4096, "drone_steps_per_s": 5.0e6}],
            "peak_memory_mb": 100.0, "threads": 2, "loop": "test", "quick": True}
    def fake_run(quick=False, peer=None):
        out = dict(fake)
        if peer is not None:
            out["peer_batch"] = [{"n": e["n"], "drone_steps_per_s": peer(e["n"])} for e in fake["batch"]]
        return out

    monkeypatch.setattr(quad_env.benchmark, "run_benchmarks", fake_run)
    monkeypatch.setattr(quad_env.benchmark, "peer_rate", lambda python, n: {1024: 2.0e6, 4096: 3.0e6}[n])
    env = types.ModuleType("quad_env.envs.benchmark")
    env.run_env_benchmarks = lambda quick: {"env_steps_per_s": 7.0e4,
                                            "vector_env": [{"n": 4096, "drone_steps_per_s": 3.0e6}]}
    monkeypatch.setitem(sys.modules, "quad_env.envs.benchmark", env)
    saved = tmp_path / "docs" / "data" / "bench.json"
    saved.parent.mkdir(parents=True)
    rc, out, _ = run_cli(capsys, "bench", "--quick", "--json", "--peer-python", sys.executable, "--save", str(saved))
    data = json.loads(out)
    assert rc == 0 and [e["n"] for e in data["peer"]["batch"]] == [1024, 4096]
    monkeypatch.setattr(quad_env.docblocks, "ROOT", tmp_path)
    table = quad_env.benchmark.readme_table()
    assert "1.67 ×, **not met**" in table  # 5 M / 3 M < 2
    assert "0.60 ×, **not met**" in table  # vector env 3 M / closed loop 5 M < 0.7
    assert "≥ 60,000: met" in table
    assert "4096 not below 1024: 1.25 ×, met" in table  # 5 M / 4 M
    fake["batch"] = [{"n": 1024, "drone_steps_per_s": 6.0e6}, {"n": 4096, "drone_steps_per_s": 5.0e6}]
    rc, _, _ = run_cli(capsys, "bench", "--quick", "--json", "--peer-python", sys.executable, "--save", str(saved))
    assert rc == 0 and "4096 not below 1024: 0.83 ×, **not met**" in quad_env.benchmark.readme_table()
    # the peer missing: said so, not a ratio
    monkeypatch.setattr(quad_env.benchmark, "peer_rate", lambda python, n: None)
    rc, out, _ = run_cli(capsys, "bench", "--quick", "--json", "--peer-python", sys.executable)
    assert rc == 0 and "did not run" in json.loads(out)["peer"]["error"]
    rc, out, _ = run_cli(capsys, "bench", "--quick", "--peer-python", sys.executable)
    assert rc == 0 and "crazyflow did not run in" in out  # the table says so too
    rc, _, err = run_cli(capsys, "bench", "--quick", "--peer-python", str(tmp_path / "no-python"))
    assert rc == 2 and "--peer-python" in err and "Traceback" not in err


def test_bench_measures_the_peer_right_after_the_closed_loop_at_each_size(monkeypatch):
    import quad_env.benchmark as bench

    order = []
    monkeypatch.setattr(bench, "drone_steps_per_second", lambda n, **kw: 1.0)
    monkeypatch.setattr(bench, "peak_memory_mb", lambda: 1.0)

    def fake_measure(n, **kw):
        order.append(("closed loop", n, kw.get("discretization", "explicit")))
        return 1.0, 10

    monkeypatch.setattr(bench, "measure", fake_measure)
    out = bench.run_benchmarks(quick=True, batch_sizes=(64, 4096), rotor_batch_sizes=(),
                               peer=lambda n: order.append(("peer", n)) or 2.0)
    explicit = [o for o in order if o[-1] != "implicit"]
    assert explicit[:4] == [("closed loop", 64, "explicit"), ("peer", 64), ("closed loop", 4096, "explicit"),
                            ("peer", 4096)]
    assert out["peer_batch"] == [{"n": 64, "drone_steps_per_s": 2.0}, {"n": 4096, "drone_steps_per_s": 2.0}]
    assert "peer_batch" not in bench.run_benchmarks(quick=True, batch_sizes=(64,), rotor_batch_sizes=())


def test_bench_alternates_the_implicit_loop_with_the_explicit_one_and_judges_the_paired_ratio(monkeypatch,
                                                                                                tmp_path):
    """The implicit loop's rate is measured in IMPLICIT_ROUNDS rounds, each the explicit loop
    (same N, same horizon) then the implicit one; the verdict is the median of the rounds'
    paired ratios, not the implicit median over the explicit batch row of minutes before."""
    import quad_env.benchmark as bench
    import quad_env.docblocks

    order = []
    rates = {"explicit": iter([4.0e6, 6.0e6, 5.0e6]), "implicit": iter([2.4e6, 3.6e6, 2.0e6])}
    monkeypatch.setattr(bench, "drone_steps_per_second", lambda n, **kw: 1.0)
    monkeypatch.setattr(bench, "peak_memory_mb", lambda: 1.0)

    def fake_measure(n, **kw):
        if n != 4096:
            return 1.0, 10
        kind = kw.get("discretization", "explicit")
        order.append(kind)
        return next(rates[kind]), 10

    monkeypatch.setattr(bench, "measure", fake_measure)
    out = bench.run_benchmarks(quick=False, batch_sizes=(64,), rotor_batch_sizes=())
    assert bench.IMPLICIT_ROUNDS == 3 and order == ["explicit", "implicit"] * 3
    (entry,) = out["implicit_batch"]
    assert entry["drone_steps_per_s"] == 2.4e6 and entry["explicit_rounds"] == [4.0e6, 6.0e6, 5.0e6]
    assert entry["ratio"] == pytest.approx(0.6)  # median of 0.6, 0.6, 0.4; 2.4 M / 5 M would say 0.48
    data = {"single_drone_steps_per_s": 3.0e5, "batch": [{"n": 4096, "drone_steps_per_s": 5.0e6}],
            "implicit_batch": out["implicit_batch"], "peak_memory_mb": 1.0}
    (tmp_path / "docs" / "data").mkdir(parents=True)
    (tmp_path / "docs" / "data" / "bench.json").write_text(json.dumps(data))
    monkeypatch.setattr(quad_env.docblocks, "ROOT", tmp_path)
    table = bench.readme_table()
    assert "(0.600 of explicit) | ≥ 0.5 of explicit (median of 3 rounds alternating with it): met" in table
    entry["ratio"] = 0.49
    (tmp_path / "docs" / "data" / "bench.json").write_text(json.dumps(data))
    assert "≥ 0.5 of explicit (median of 3 rounds alternating with it): **not met**" in bench.readme_table()
    del entry["ratio"]  # the data of earlier runs: against the batch row
    (tmp_path / "docs" / "data" / "bench.json").write_text(json.dumps(data))
    assert "(0.480 of explicit) | ≥ 0.5 of explicit: **not met**" in bench.readme_table()
    order.clear()
    rates = {"explicit": iter([1.0]), "implicit": iter([1.0])}
    bench.run_benchmarks(quick=True, batch_sizes=(64,), rotor_batch_sizes=())
    assert order == ["explicit", "implicit"]  # a quick run: one round


def test_bench_alternates_rounds_with_the_peer_and_judges_the_median_paired_ratio(capsys, monkeypatch, tmp_path):
    """A full run with a peer measures the closed loop and the peer in turn, PEER_ROUNDS times
    at each N; the batch's rate is the median of its rounds, the verdict the median of the
    rounds' paired ratios, not the ratio of the two medians (a round slowed by load hits both
    of its figures)."""
    import quad_env.benchmark as bench
    import quad_env.docblocks

    order, horizons = [], []
    ours = iter([4.0e6, 6.0e6, 5.0e6])  # closed loop, round by round at 4096
    theirs = iter([2.0e6, 2.4e6, 3.2e6])  # the peer right after each
    monkeypatch.setattr(bench, "drone_steps_per_second", lambda n, **kw: 1.0)
    monkeypatch.setattr(bench, "peak_memory_mb", lambda: 1.0)

    def fake_measure(n, **kw):
        if kw.get("discretization") == "implicit":
            return 1.0, 10
        order.append("closed loop")
        horizons.append(kw.get("steps"))
        return next(ours), 10

    monkeypatch.setattr(bench, "measure", fake_measure)
    monkeypatch.setattr(bench, "IMPLICIT_BATCH_SIZES", ())  # (its rounds: the next test)
    out = bench.run_benchmarks(quick=False, batch_sizes=(4096,), rotor_batch_sizes=(),
                               peer=lambda n: order.append("peer") or next(theirs))
    assert bench.PEER_ROUNDS == 3 and order == ["closed loop", "peer"] * 3
    assert horizons == [None, 10, 10]  # the first round calibrates the horizon, the others run it
    assert out["batch"] == [{"n": 4096, "drone_steps_per_s": 5.0e6, "rounds": [4.0e6, 6.0e6, 5.0e6]}]
    (entry,) = out["peer_batch"]
    assert entry["drone_steps_per_s"] == 2.4e6 and entry["rounds"] == [2.0e6, 2.4e6, 3.2e6]
    assert entry["ratio"] == pytest.approx(2.0)  # median of 2.0, 2.5, 1.5625; 5 M / 2.4 M would say 2.08
    # the README's verdict is the paired median
    data = {"single_drone_steps_per_s": 3.0e5, "batch": out["batch"], "peak_memory_mb": 1.0,
            "peer": {"name": "crazyflow, test", "batch": out["peer_batch"]}}
    (tmp_path / "docs" / "data").mkdir(parents=True)
    (tmp_path / "docs" / "data" / "bench.json").write_text(json.dumps(data))
    monkeypatch.setattr(quad_env.docblocks, "ROOT", tmp_path)
    assert "at 4096 (median of 3 rounds in turn): 2.00 ×, met" in bench.readme_table()
    entry["ratio"] = 1.9
    (tmp_path / "docs" / "data" / "bench.json").write_text(json.dumps(data))
    assert "at 4096 (median of 3 rounds in turn): 1.90 ×, **not met**" in bench.readme_table()
    from quad_env.commands.bench import format_table
    assert "closed loop / crazyflow, 4096, 3 rounds" in format_table({**data, "quick": False})
    # a round where the peer did not run: no rate and no ratio (the command says it did not run)
    ours, theirs = iter([1.0, 1.0, 1.0]), iter([2.0, None, 2.0])
    out = bench.run_benchmarks(quick=False, batch_sizes=(64,), rotor_batch_sizes=(), peer=lambda n: next(theirs))
    assert out["peer_batch"] == [{"n": 64, "drone_steps_per_s": None}]


def test_benchmark_functions_measure_something():
    from quad_env.benchmark import drone_steps_per_second, initial_states, peak_memory_mb

    assert drone_steps_per_second(4, target_seconds=0.02, repeats=1) > 1000
    x0 = initial_states(5)
    assert x0.shape == (5, 12) and not np.array_equal(x0[0], x0[1])
    assert peak_memory_mb() > 10


#: The console script of the environment this interpreter runs in (beside it: found without the
#: venv on PATH), else the one on PATH.
CONSOLE_SCRIPT = shutil.which("quadtrack", path=os.path.dirname(sys.executable)) or shutil.which("quadtrack")


@pytest.mark.skipif(CONSOLE_SCRIPT is None, reason="the quadtrack console script is not installed")
def test_console_script():
    env = dict(os.environ, MPLBACKEND="Agg")
    bad = subprocess.run([CONSOLE_SCRIPT, "simulate", "--dt", "0"], capture_output=True, text=True, env=env,
                         timeout=120)
    assert bad.returncode == 2
    assert len(bad.stderr.strip().splitlines()) == 1 and "Traceback" not in bad.stderr
    good = subprocess.run([CONSOLE_SCRIPT, "simulate", "--duration", "0.5", "--json"], capture_output=True,
                          text=True, env=env, timeout=300)
    assert good.returncode == 0, good.stderr
    assert SIMULATE_KEYS <= set(json.loads(good.stdout))


@pytest.mark.parametrize("argv, message", [
    (["--episodes", "0"], "episodes must be a positive integer, got 0"),
    (["--seed", "5"], "evaluation seeds must be >= 1000000"),
])
def test_evaluate_refuses_its_seeds_before_it_loads_a_model(capsys, monkeypatch, argv, message):
    """The held-out seeds were checked after the models had loaded (the rotor set: five)."""
    import agents.evaluate
    import agents.policy

    def refuse(*args, **kwargs):
        raise AssertionError("a model was loaded before the seeds were checked")

    for name in ("load_pretrained", "load_pretrained_rotor"):
        monkeypatch.setattr(agents.evaluate, name, refuse)
    monkeypatch.setattr(agents.policy, "load_policy", refuse)
    for source in (["--pretrained", "rotor"], ["--pretrained", "paper"], ["--model", "any.zip"]):
        rc, _, err = run_cli(capsys, "evaluate", *source, *argv)
        assert rc == 2 and err.count("\n") == 1 and message in err, (source, err)


def test_the_peer_tables_share_is_the_paired_ratio_and_the_machines_table_has_every_run(tmp_path, monkeypatch):
    """docs/PERFORMANCE.md: the vector env's share in the peer table is the median of the paired
    ratios where the run has it (scripts/peer_comparison.py), the rows' quotient in older data;
    the table of machines has a column per run, the README's first."""
    from quad_env import benchmark as bench
    from quad_env import docblocks

    (tmp_path / "docs" / "data").mkdir(parents=True)
    monkeypatch.setattr(docblocks, "ROOT", tmp_path)
    peer = {"date": "d", "machine": "M", "cpus": 2, "peer": "p",
            "rows": [{"n": 4096, "closed_loop": 8.0e6, "crazyflow": 2.0e6, "vector_env": 4.0e6,
                      "vector_closed_loop": 6.0e6, "vector_share": 0.61},
                     {"n": 1024, "closed_loop": 8.0e6, "crazyflow": 2.0e6, "vector_env": 4.0e6}]}
    (tmp_path / bench.PEER_DATA).write_text(json.dumps(peer))
    run = {"single_drone_steps_per_s": 3.0e5, "batch": [{"n": 1024, "drone_steps_per_s": 5.0e6},
                                                        {"n": 4096, "drone_steps_per_s": 4.0e6}],
           "peak_memory_mb": 1.0, "date": "README's date", "machine": "M"}
    (tmp_path / bench.BENCH_DATA).write_text(json.dumps(run))
    table = bench.peer_table()
    assert "| 4096 | 8.00 M | 4.00 M | 2.00 M | 4.00 | 0.61 |" in table  # (8 / 4 would say 0.50)
    assert "| 1024 | 8.00 M | 4.00 M | 2.00 M | 4.00 | 0.50 |" in table
    others = []
    for i, path in enumerate(bench.OTHER_BENCH_DATA):
        others.append({**run, "date": f"date {i}", "batch": [{"n": 1024, "drone_steps_per_s": 5.0e6},
                                                             {"n": 4096, "drone_steps_per_s": 6.0e6 + i}]})
        (tmp_path / path).write_text(json.dumps(others[-1]))
    table = bench.machines_table()
    head = table.splitlines()[0]
    assert head.startswith("| | M, README's date (the README's) | M, date 0 |")
    assert head.count("|") == len(bench.OTHER_BENCH_DATA) + 3  # (a label column, the README's, the others)
    assert "| closed loop, 4096 / 1024 drones | 0.80 | 1.20 |" in table
    assert table.count("its verdicts included") == len(bench.OTHER_BENCH_DATA)
