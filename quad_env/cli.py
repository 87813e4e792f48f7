"""The ``quadtrack`` command: one sub-command per module of ``quad_env.commands``.

Each command module defines ``add_parser(subparsers)`` (which registers its arguments and
sets ``func``) and keeps heavy imports inside its run function.

Errors
------
A command checks its whole input before it runs anything: inside ``with user_input():`` a
``ValueError`` raised by the library about the user's arguments (a bad name, a refused
expression, a file that cannot be written) becomes a :class:`UserError`, which :func:`main`
prints as one line on stderr with exit status 2. Argparse errors are reported the same way.
Anything raised later, while the command runs, is an internal error and keeps its
traceback (exit status 1): it is never disguised as the user's mistake.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import shlex
import sys

COMMANDS = ("simulate", "compare", "bench", "reproduce", "train", "evaluate", "plot_run", "sweep", "montecarlo")


class UserError(Exception):
    """An error caused by the user's input: printed as one line, exit status 2."""


@contextlib.contextmanager
def user_input():
    """Validate the user's input inside this block: a ``ValueError`` becomes a :class:`UserError`."""
    try:
        yield
    except UserError:
        raise
    except ValueError as exc:
        raise UserError(str(exc).strip() or type(exc).__name__) from None


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, status 2 (argparse prints usage + error otherwise)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every command of :data:`COMMANDS` (a module that fails to
    import is a bug and raises, rather than leaving its command out)."""
    parser = _Parser(prog="quadtrack", description="Quadrotor trajectory tracking: the ARPTNSMC paper's "
                     "controllers, environments and residual-RL agents.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in COMMANDS:
        importlib.import_module(f"quad_env.commands.{name}").add_parser(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    args.invocation = "quadtrack " + shlex.join(argv)  # written into the files a command produces
    _first_run_notice()
    try:
        result = args.func(args)
    except UserError as exc:
        message = str(exc).strip().splitlines()[0] if str(exc).strip() else exc.__class__.__name__
        print(f"quadtrack {args.command}: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"quadtrack {args.command}: interrupted", file=sys.stderr)
        return 130
    return int(result or 0)


_NOTICE = {"registered": False}


def _first_run_notice() -> None:
    """Once per installation (an empty kernel cache): say on stderr, when the first kernel
    starts compiling, that the kernels compile now (a run that stops at bad input says nothing).

    The listener is registered at most once per process, so that ``main`` called many times
    in one interpreter (tests, notebooks) still says it once; it is one line with the
    environments' own compile notice (:func:`quad_env._numba_cache.notice`)."""
    from quad_env import _numba_cache

    if _NOTICE["registered"] or not _numba_cache.cold_cache():
        return
    from numba.core import event

    message = ("quadtrack: first run after installation: compiling the numerical kernels (up to about "
               f"{_numba_cache.EXPECTED_COMPILE_SECONDS} s on a 2-core machine, once; they are cached for later "
               "runs) ...")
    _NOTICE["registered"] = True
    event.register("numba:compile", _numba_cache.CompileNotice(message))


if __name__ == "__main__":
    # ``python -m quad_env.cli``: run the package's module (not this __main__ copy), so that
    # the UserError raised by the commands is the class main() catches.
    from quad_env.cli import main as package_main

    sys.exit(package_main())
