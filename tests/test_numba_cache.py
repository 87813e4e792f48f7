"""The kernel cache key: every module the kernels depend on, and nothing the user edits for other reasons."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from quad_env import _numba_cache

ROOT = Path(_numba_cache.__file__).resolve().parent.parent


@pytest.fixture()
def tree(tmp_path):
    for package in _numba_cache.PACKAGES:
        shutil.copytree(ROOT / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__"))
    return tmp_path


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, f"{old!r} not in {path}"
    path.write_text(text.replace(old, new, 1))


@pytest.mark.parametrize("module, old, new", [
    ("quad_env/envs/core.py", "OBS_SLIDING = 12", "OBS_SLIDING = 13"),   # a layout the env kernels read
    ("quad_env/params.py", "gravity: float = 9.81", "gravity: float = 9.80665"),  # a record's default
    ("controllers/base.py", "class SingularInputGainError(ValueError):",
     "class SingularInputGainError(ArithmeticError):"),
    ("controllers/fuzzy.py", "(2.0, 1.0), (2.0, 0.8), (2.0, 0.6),", "(2.0, 1.0), (2.0, 0.8), (2.0, 0.7),"),
])
def test_a_change_the_kernels_depend_on_changes_the_key(tree, module, old, new):
    before = _numba_cache.source_hash(tree)
    _edit(tree / module, old, new)
    assert _numba_cache.source_hash(tree) != before


def test_modules_the_kernels_do_not_use_leave_the_key(tree):
    before = _numba_cache.source_hash(tree)
    _edit(tree / "quad_env/commands/simulate.py", '"""', '"""Edited. ')
    _edit(tree / "quad_env/cli.py", '"""', '"""Edited. ')
    assert _numba_cache.source_hash(tree) == before


def test_the_key_covers_the_kernel_modules_and_their_imports():
    names = {p.relative_to(ROOT).as_posix() for p in _numba_cache.kernel_modules()}
    for module in ("controllers/arptnsmc.py", "controllers/base.py", "quad_env/envs/core.py", "quad_env/params.py",
                   "quad_env/model.py", "quad_env/plant.py", "quad_env/loop.py", "quad_env/envs/kernels.py"):
        assert module in names, module
    assert "quad_env/cli.py" not in names and "quad_env/commands/compare.py" not in names


def test_the_first_run_notice_comes_once_when_a_kernel_compiles(monkeypatch, capsys):
    import numba
    from numba.core import event

    from quad_env import cli

    monkeypatch.setattr(_numba_cache, "cold_cache", lambda: True)
    monkeypatch.setattr(cli, "_NOTICE", {"registered": False})
    monkeypatch.setattr(_numba_cache, "_NOTICE_GIVEN", {"given": False})
    before = list(event._registered.get("numba:compile", []))
    try:
        cli._first_run_notice()
        cli._first_run_notice()                       # main() called twice in one process
        assert capsys.readouterr().err == ""          # nothing until something compiles
        numba.njit(lambda x: x + 1)(1)
        numba.njit(lambda x: x + 2)(1)
        err = capsys.readouterr().err
    finally:
        event._registered["numba:compile"] = before
    assert err.count("first run after installation") == 1, err


def test_an_environment_says_once_that_its_kernels_compile(monkeypatch, capsys):
    """quad_env.envs.batch listens to numba's compile event (a cache miss) for the functions of
    quad_env.envs: a real compile of one says COMPILE_NOTICE once per process, with the CLI's
    first-run notice one line between them; compiling other functions says nothing."""
    import numba
    from numba.core import event

    from quad_env.envs import batch

    ours = [listener for listener in event._registered.get("numba:compile", [])
            if listener is batch._COMPILE_LISTENER]
    assert len(ours) == 1  # (registered by the import, once)
    # only that listener for this test (the CLI's first-run notice may be registered in this process)
    monkeypatch.setitem(event._registered, "numba:compile", ours)
    monkeypatch.setattr(_numba_cache, "_NOTICE_GIVEN", {"given": False})
    namespace = {"__name__": "quad_env.envs.a_new_module"}
    exec("def one(x):\n    return x + 1\ndef two(x):\n    return x + 2\n", namespace)  # (fixed source)
    numba.njit(lambda x: x + 3)(1)  # (this test module's function: not the environments')
    anonymous = {}
    exec("def three(x):\n    return x + 3\n", anonymous)  # (no __name__: a function whose __module__ is None)
    assert anonymous["three"].__module__ is None
    numba.njit(anonymous["three"])(1)
    assert capsys.readouterr().err == ""
    numba.njit(namespace["one"])(1)
    numba.njit(namespace["two"])(1)
    assert capsys.readouterr().err == batch.COMPILE_NOTICE + "\n"
    _numba_cache.notice("quadtrack: first run after installation: ...")  # (the CLI's, later in the process)
    assert capsys.readouterr().err == ""


def test_bad_input_on_an_empty_cache_says_only_the_error(tmp_path):
    import os
    import subprocess
    import sys

    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "empty"))
    done = subprocess.run([sys.executable, "-m", "quad_env.cli", "simulate", "--controller", "nope"],
                          capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and "first run" not in done.stderr, done.stderr


def test_compile_ahead_starts_a_helper_only_on_a_cold_cache_with_two_cpus(monkeypatch):
    from quad_env import _warmup

    started = []
    monkeypatch.setattr(_warmup.subprocess, "Popen", lambda argv, **kw: started.append(argv) or _Done())
    for cold, cpus, names, expect in ((False, 2, ["cntsmc"], False), (True, 1, ["cntsmc"], False),
                                      (True, 2, [], False), (True, 2, ["cntsmc", "ftrznn"], True)):
        monkeypatch.setattr(_numba_cache, "cold_cache", lambda cold=cold: cold)
        monkeypatch.setattr(_warmup, "usable_cpus", lambda cpus=cpus: cpus)
        started.clear()
        _warmup.compile_ahead(names).wait()
        assert bool(started) is expect
        if expect:
            assert started[0][1:] == ["-m", "quad_env._warmup", "explicit", "cntsmc", "ftrznn"]


class _Done:
    def wait(self, timeout=None):
        return 0


def test_the_helper_compiles_the_loop_the_command_runs(tmp_path):
    # The helper's simulate() must ask for the same loop types as the command's (else the
    # command compiles again): after the helper ran, the command's run loads from the cache.
    import os
    import subprocess
    import sys

    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    subprocess.run([sys.executable, "-m", "quad_env._warmup", "explicit", "ftrznn"], check=True, env=env,
                   timeout=600)
    code = ("import quad_env.loop as L; from quad_env.simulator import simulate; from controllers import FTRZNN; "
            "simulate(FTRZNN(), 'lissajous', '3*sin(3*t)', None, duration=0.5, dt=2e-3); "
            "print(sum(L.closed_loop.stats.cache_misses.values()), sum(L.closed_loop.stats.cache_hits.values()))")
    out = subprocess.run([sys.executable, "-c", code], check=True, env=env, capture_output=True, text=True,
                         timeout=600).stdout.split()
    assert out == ["0", "1"], out


def _compile_cost():
    import importlib.util

    path = Path(__file__).resolve().parent.parent / "scripts" / "compile_cost.py"
    spec = importlib.util.spec_from_file_location("compile_cost", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module, path


def test_compile_cost_counts_each_function_without_the_ones_it_compiled_on_the_way():
    own_compile_times = _compile_cost()[0].own_compile_times
    c, lock = "numba:compile", "numba:llvm_lock"
    events = [(0.0, c, True, "outer"), (1.0, c, True, "inner"), (1.5, lock, True, ""), (2.5, lock, False, ""),
              (3.0, c, True, "leaf"), (3.5, c, False, "leaf"), (4.0, c, False, "inner"),
              (5.0, c, True, "inner"), (5.5, c, False, "inner"), (7.0, c, False, "outer")]
    own, count, llvm = own_compile_times(events)
    # outer spans 7 s, of which inner took 3 + 0.5; inner's first compile 3 s, of which leaf 0.5
    assert own == {"outer": 3.5, "inner": 3.0, "leaf": 0.5}
    assert count == {"outer": 1, "inner": 2, "leaf": 1}
    assert llvm == 1.0


@pytest.mark.parametrize("argv, message", [(["--env-id", "Bogus-v0"], "is not registered"),
                                           (["--top", "0"], "--top must be >= 1")])
def test_compile_cost_refuses_bad_input_with_status_2(argv, message):
    path = _compile_cost()[1]
    proc = subprocess.run([sys.executable, str(path), *argv], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and message in proc.stderr and "Traceback" not in proc.stderr


def test_an_index_that_names_a_module_this_process_lacks_is_a_cache_miss(tmp_path):
    """A kernel compiled for a user's record type pickles the type's module into its index; a
    process without that module read the index with ModuleNotFoundError, and every command
    failed until the cache was cleared. Now the index reads as empty (the kernel compiles)."""
    import pickle

    import numba
    from numba.core import caching

    index = caching.IndexDataCacheFile(str(tmp_path), "kernel-1", ("stamp", 1))
    with open(tmp_path / "kernel-1.nbi", "wb") as out:
        pickle.dump(numba.__version__, out)
        out.write(b"cquadtrack_user_module_that_is_not_here\nToyRecord\n.")  # (a pickled reference to its class)
    assert index._load_index() == {}
    index.save("key", b"data")  # and the next save writes a readable index
    assert index._load_index() == {"key": "kernel-1.1.nbc"}
