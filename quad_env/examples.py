"""The README's example runs of ``quadtrack``: one list of them, and the generated blocks that show
their output.

``python scripts/readme_examples.py`` runs every command of :data:`EXAMPLES` (as a user would, in
a fresh process, in a temporary folder for the files they write) and saves what each printed to
:data:`EXAMPLES_DATA`; the README's blocks ``readme-*`` are rendered from it
(:mod:`quad_env.docblocks`), so that an example's output is what the command prints, not what it
printed when someone pasted it.
"""

from __future__ import annotations

import json
import shlex
import textwrap

#: The JSON of ``python scripts/readme_examples.py``.
EXAMPLES_DATA = "docs/data/readme_examples.json"

#: The README's example commands (the arguments after ``quadtrack``), by the name of their block.
EXAMPLES = {
    "main": ("compare", "--trajectory", "butterfly", "--disturbance", "0", "--out", "butterfly.png"),
    "simulate": ("simulate", "--controller", "arptnsmc", "--trajectory", "butterfly", "--disturbance", "3*sin(3*t)",
                 "--plot", "run.png"),
    "simulate-json": ("simulate", "--controller", "cntsmc", "--trajectory", "butterfly", "--disturbance", "3",
                      "--duration", "10", "--json"),
    "compare-sine": ("compare", "--trajectory", "butterfly", "--disturbance", "3*sin(3*t)"),
}

#: Width at which a JSON example is wrapped for the page (it prints one line).
JSON_WIDTH = 110


def command_line(name: str) -> str:
    """The shell command of example ``name``."""
    return shlex.join(("quadtrack", *EXAMPLES[name]))


def _run(data: dict, name: str) -> dict:
    """Example ``name``'s run in ``data`` (:data:`EXAMPLES_DATA`), which must have run its command."""
    run = data["examples"][name]
    if tuple(run["argv"]) != EXAMPLES[name]:
        raise ValueError(f"{EXAMPLES_DATA} ran {run['argv']} for {name!r}, not {list(EXAMPLES[name])}: "
                         "run python scripts/readme_examples.py")
    return run


def _wrapped_json(output: str) -> str:
    """A one-line JSON object wrapped at :data:`JSON_WIDTH` between its entries (and a list of
    numbers too long for a line between its items)."""
    lines, line = [], "{"
    items = [f"{json.dumps(k)}: {json.dumps(v)}" for k, v in json.loads(output).items()]
    for i, item in enumerate(items):
        piece = item + ("," if i < len(items) - 1 else "}")
        if len(line) + 1 + len(piece) > JSON_WIDTH and line != "{":
            lines.append(line)
            line = " " + piece
        else:
            line = line + piece if line == "{" else line + " " + piece
    lines.append(line)
    # an entry wider than the page on its own line: a list of numbers, broken between its items
    # (no break falls inside a string)
    return "\n".join(textwrap.fill(x, JSON_WIDTH, subsequent_indent="    ", break_long_words=False,
                                   break_on_hyphens=False) if len(x) > JSON_WIDTH and '"' not in x.split(": ", 1)[-1]
                      else x for x in lines)


def console(name: str, prompt: bool = True) -> str:
    """Example ``name``'s output as a console block (with its command line after ``$`` when
    ``prompt``), and the date and machine of the run."""
    from quad_env import docblocks
    from quad_env.benchmark import machine_label

    facts = docblocks.data(EXAMPLES_DATA)
    output = _run(facts, name)["output"].rstrip("\n")
    wrapped = "--json" in EXAMPLES[name]  # (one line of JSON: wrapped for the page)
    if wrapped:
        output = _wrapped_json(output)
    head = f"$ {command_line(name)}\n" if prompt else ""
    note = "; it prints one line, wrapped here" if wrapped else ""
    return f"```\n{head}{output}\n```\n\n(`python scripts/readme_examples.py` on {facts['date']}, " \
           f"{machine_label(facts)}{note}.)\n"


def readme_main() -> str:
    """The README's main command's output (its command line stands above the block)."""
    return console("main", prompt=False)


def readme_simulate() -> str:
    return console("simulate")


def readme_simulate_json() -> str:
    return console("simulate-json")


def readme_compare_sine() -> str:
    return console("compare-sine")
