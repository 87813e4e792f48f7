"""How the package's kernels compile: the cache key, the cache folder, an LLVM option, and the
overloads that dispatch to one kernel.

Imported (first) by ``quad_env`` and ``controllers``, before any kernel is compiled.

The cache key
-------------
numba's own cache key is the modification time of the file that defines a kernel, not of
the files whose functions, constants and records it uses: after an edit of
``controllers/fuzzy.py``, a cached simulator kernel would silently keep the old fuzzy gain.
So the cache lives in a folder named by a hash of the source of every module the kernels
depend on: the modules of ``quad_env`` and ``controllers`` that define compiled code
(:data:`KERNEL_MARKERS`), and every module of the package they import, directly or through
others (found by parsing their imports, :func:`kernel_modules`). Editing any of them (a constant of the environments'
configuration, a record's fields) starts a fresh cache.

The folder is ``$NUMBA_CACHE_DIR/quadtrack-<hash>`` when that variable is set, else
``~/.cache/quadtrack/numba/<hash>``; in the latter, the five most recent folders are kept
(a folder the user names is left alone).

An index that cannot be read
----------------------------
numba keeps one index per cached function, a pickle of every signature it was compiled for.
A kernel compiled for a user's own record type (a controller registered with
:func:`controllers.kernels.register_control` in the user's module) pickles that type by its
module, and a later process without that module on its path failed to read the index
(``ModuleNotFoundError`` from numba's cache): every command then stopped with a traceback
until the cache was cleared. :func:`_tolerant_index_loading` makes such an index a cache miss
(the kernel compiles again and the index is rewritten), for every numba cache of the process.

The LLVM option
---------------
:data:`LLVM_OPTIONS` raises LLVM's inlining threshold while the kernels compile: they are
loops over drones that call small math functions (fast_exp, the parts of p1, the fuzzy
memberships), and a loop vectorises only when those calls are inlined; with LLVM's default
threshold (about 250) the larger ones (p1's parts: two exp, a log and an asin) stay calls
and the control law runs about three times slower. The option is process-wide: numba code
compiled after quadtrack is imported may be inlined more, nothing else changes. It is part
of the cache key.
"""

from __future__ import annotations

import ast
import hashlib
import os
import pickle
import shutil
import sys
from pathlib import Path

import numba
from numba.core import event

#: LLVM command-line options set before the kernels compile (module docstring).
LLVM_OPTIONS = ("-inline-threshold=3000",)

#: Rough wall time of the first ``quadtrack compare`` on an empty cache, for the notice: the
#: README's ``quadtrack compare --trajectory butterfly --disturbance 0 --out butterfly.png`` took
#: 52.7 s with ``NUMBA_CACHE_DIR`` an empty directory on the 2-core Zen 1 machine of
#: docs/PERFORMANCE.md (2026-12-24; the notice said 20 s before).
EXPECTED_COMPILE_SECONDS = 60

PACKAGES = ("quad_env", "controllers")
#: A module that contains one of these defines compiled code.
KERNEL_MARKERS = (b"njit", b"@overload", b"structref.register")
_ROOT = Path(__file__).resolve().parent.parent
_COLD = False


def _module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path, name: str) -> set:
    """Names of the modules ``path`` (module ``name``) imports, relative imports resolved."""
    tree = ast.parse(path.read_bytes())
    out = set()
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            out.add(base)
            out.update(f"{base}.{alias.name}" for alias in node.names)  # `from pkg import module`
    return out


def kernel_modules(root: Path = _ROOT) -> list:
    """Paths of the package modules the kernels depend on (module docstring), sorted."""
    modules = {}
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            modules[_module_name(path, root)] = path
    todo = [name for name, path in modules.items() if any(m in path.read_bytes() for m in KERNEL_MARKERS)]
    seen = set()
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        for imported in _imports(modules[name], name):
            while imported and imported not in modules:  # `quad_env.plant.advance` -> `quad_env.plant`
                imported = imported.rpartition(".")[0]
            if imported and imported not in seen:
                todo.append(imported)
    return sorted(modules[name] for name in seen)


def source_hash(root: Path = _ROOT) -> str:
    """The cache key: numba's version, :data:`LLVM_OPTIONS` and the source of every kernel module."""
    digest = hashlib.sha1(numba.__version__.encode())
    digest.update(" ".join(LLVM_OPTIONS).encode())
    for path in kernel_modules(root):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def cold_cache() -> bool:
    """True when this process started with an empty kernel cache (the first run after an
    installation or an edit: the kernels it uses compile, which takes a while)."""
    return _COLD


def _configure() -> None:
    global _COLD
    if getattr(numba.config, "_quadtrack_cache_configured", False):
        return
    import llvmlite.binding as llvm

    for option in LLVM_OPTIONS:
        llvm.set_option("quadtrack", option)
    key = source_hash()
    user_dir = os.environ.get("NUMBA_CACHE_DIR")
    base = Path(user_dir) if user_dir else Path.home() / ".cache" / "quadtrack" / "numba"
    target = base / (f"quadtrack-{key}" if user_dir else key)
    try:
        target.mkdir(parents=True, exist_ok=True)
    except OSError:
        return  # read-only home: numba falls back to its default locations
    _COLD = not any(target.rglob("*.nbi"))
    numba.config.CACHE_DIR = str(target)
    numba.config._quadtrack_cache_configured = True
    if not user_dir:
        old = sorted((p for p in base.iterdir() if p.is_dir() and p != target), key=lambda p: p.stat().st_mtime)
        for path in old[:-4]:
            shutil.rmtree(path, ignore_errors=True)


def _tolerant_index_loading() -> None:
    """An index that cannot be unpickled reads as empty: a cache miss (module docstring)."""
    from numba.core import caching

    load = getattr(caching.IndexDataCacheFile, "_load_index", None)
    if load is None or getattr(load, "_quadtrack_tolerant", False):
        return

    def _load_index(self):
        try:
            return load(self)
        except (ImportError, AttributeError, EOFError, pickle.UnpicklingError):
            return {}

    _load_index._quadtrack_tolerant = True
    caching.IndexDataCacheFile._load_index = _load_index


_configure()
_tolerant_index_loading()


# --------------------------------------------------------------------------------------
# Overloads that dispatch to one kernel
# --------------------------------------------------------------------------------------
#: The options of the package's kernels (``numba.njit(cache=True, nogil=True,
#: error_model="numpy")``), given to the overloads that :func:`implementation` serves.
OVERLOAD_OPTIONS = {"cache": True, "nogil": True, "error_model": "numpy"}


def implementation(kernel, wrapper):
    """What an overload that dispatches to ``kernel`` returns: ``kernel``'s own Python function
    when ``kernel`` is a numba dispatcher compiled with :data:`OVERLOAD_OPTIONS` (and the
    overload is too), else ``wrapper`` (a function that calls ``kernel`` with the same
    arguments).

    numba optimises and emits the machine code of every function it compiles over everything
    that function calls. A wrapper is one more such function: the whole kernel below it
    (a control law, a cascade with its attitude loop) was optimised and emitted once more for
    each wrapper between the loops and the law when a configuration compiled. Compiled as the
    overload's implementation, the kernel's function is that level itself. The numbers are the
    same (the same code, compiled with the same options; only the level at which LLVM inlines
    it changes).
    """
    options = getattr(kernel, "targetoptions", None)
    py_func = getattr(kernel, "py_func", None)
    if py_func is None or options is None:
        return wrapper
    if options.get("error_model") != OVERLOAD_OPTIONS["error_model"] or not options.get("nogil"):
        return wrapper
    if options.get("fastmath") or options.get("boundscheck"):
        return wrapper
    return py_func


# --------------------------------------------------------------------------------------
# Saying that kernels compile
# --------------------------------------------------------------------------------------
_NOTICE_GIVEN = {"given": False}


def notice(message: str) -> None:
    """Print ``message`` on stderr if no notice was given before in this process: the CLI's
    first-run notice (quad_env.cli) and the environments' compile notice (quad_env.envs.batch)
    say one line between them, whichever compiles first."""
    if not _NOTICE_GIVEN["given"]:
        _NOTICE_GIVEN["given"] = True
        print(message, file=sys.stderr, flush=True)


class CompileNotice(event.Listener):
    """A listener of numba's ``numba:compile`` event (numba raises it only where a kernel is not
    in the cache) that gives ``message`` (:func:`notice`) when a function starts compiling: any
    function, or (``modules``) one of a module whose name starts with ``modules``."""

    def __init__(self, message: str, modules: str | None = None):
        self.message, self.modules = message, modules

    def on_start(self, ev):
        if self.modules is not None:
            module = getattr(getattr(ev.data.get("dispatcher"), "py_func", None), "__module__", None)
            if not (isinstance(module, str) and module.startswith(self.modules)):  # (None for generated functions)
                return
        notice(self.message)

    def on_end(self, ev):
        pass
