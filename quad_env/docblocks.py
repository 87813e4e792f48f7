"""Generated blocks in the documentation: every number a doc quotes comes from code.

A document marks a generated block with two lines, in Markdown::

    <!-- generated: NAME -->
    ...the block, written by its renderer...
    <!-- end generated: NAME -->

and in a Python docstring with the reST comments ``.. generated: NAME`` and
``.. end generated: NAME``. :data:`BLOCKS` says, for each block, which file holds it and
which function renders it (from data a command or a script wrote: a model's JSON, a
statistics JSON). ``python scripts/update_docs.py`` rewrites every block from its data;
``tests/test_docs.py`` fails when a block differs from what its renderer gives, so a number
typed into a doc by hand, or data regenerated without the docs, shows up.
"""

from __future__ import annotations

import importlib
import json
import re
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def data(path: str):
    """The JSON at ``path`` (from the repository root) that a renderer renders a block from."""
    with open(ROOT / path, encoding="utf-8") as handle:
        return json.load(handle)


@dataclass(frozen=True)
class Block:
    """A generated block: its ``name``, the ``path`` (from the repository root) of the file that
    holds it, and its renderer ``"module:function"`` (no arguments, returns the block's text)."""

    name: str
    path: str
    renderer: str

    def render(self) -> str:
        module, function = self.renderer.split(":")
        return getattr(importlib.import_module(module), function)().rstrip("\n") + "\n"


#: Every generated block of the repository's documentation.
BLOCKS: tuple[Block, ...] = (
    Block("residual-benchmark-statistics", "docs/ENVIRONMENTS.md", "agents.preset_statistics:markdown"),
    Block("residual-benchmark-statistics", "quad_env/envs/presets.py", "agents.preset_statistics:docstring"),
    Block("residual-rl-headline", "docs/RESIDUAL_RL.md", "agents.rl_report:headline"),
    Block("residual-rl-implicit-expert", "docs/RESIDUAL_RL.md", "agents.preset_statistics:expert_discretizations"),
    Block("residual-rl-console", "docs/RESIDUAL_RL.md", "agents.rl_report:console_table"),
    Block("residual-rl-results", "docs/RESIDUAL_RL.md", "agents.rl_report:results"),
    Block("residual-rl-readme", "README.md", "agents.rl_report:readme"),
    Block("rotor-benchmark-statistics", "docs/RESIDUAL_RL.md", "agents.rotor_statistics:markdown"),
    Block("rotor-benchmark-expert", "docs/RESIDUAL_RL.md", "agents.rotor_expert:markdown"),
    Block("rotor-benchmark-results", "docs/RESIDUAL_RL.md", "agents.rotor_report:markdown"),
    Block("rotor-benchmark-pilots", "docs/RESIDUAL_RL.md", "agents.rotor_report:pilots_markdown"),
    Block("rotor-benchmark-learned", "docs/RESIDUAL_RL.md", "agents.rotor_report:learned_markdown"),
    Block("rotor-benchmark-divergence", "docs/RESIDUAL_RL.md", "agents.rotor_divergence:markdown"),
    Block("rotor-benchmark-geometric", "docs/RESIDUAL_RL.md", "agents.rotor_geometric:markdown"),
    Block("rotor-benchmark-shield", "docs/RESIDUAL_RL.md", "agents.rotor_shield:markdown"),
    Block("rotor-benchmark-training-range", "docs/RESIDUAL_RL.md", "agents.rotor_training_range:markdown"),
    Block("performance", "README.md", "quad_env.benchmark:readme_table"),
    Block("bench-console", "README.md", "quad_env.commands.bench:readme_console"),
    Block("readme-main", "README.md", "quad_env.examples:readme_main"),
    Block("readme-simulate", "README.md", "quad_env.examples:readme_simulate"),
    Block("readme-simulate-json", "README.md", "quad_env.examples:readme_simulate_json"),
    Block("readme-compare-sine", "README.md", "quad_env.examples:readme_compare_sine"),
    Block("performance", "docs/ENVIRONMENTS.md", "quad_env.benchmark:readme_table"),
    Block("peer-comparison", "docs/PERFORMANCE.md", "quad_env.benchmark:peer_table"),
    Block("operation-count", "docs/PERFORMANCE.md", "quad_env.benchmark:operation_table"),
    Block("env-cost", "docs/PERFORMANCE.md", "quad_env.benchmark:env_cost_table"),
    Block("other-machines", "docs/PERFORMANCE.md", "quad_env.benchmark:machines_table"),
)


def _markers(path: str, name: str) -> tuple[str, str]:
    if path.endswith(".py"):
        return (rf"^[ \t]*\.\. generated: {re.escape(name)}[ \t]*\n",
                rf"^[ \t]*\.\. end generated: {re.escape(name)}[ \t]*$")
    return rf"^<!-- generated: {re.escape(name)} -->[ \t]*\n", rf"^<!-- end generated: {re.escape(name)} -->[ \t]*$"


def _span(text: str, path: str, name: str) -> tuple[int, int]:
    begin, end = _markers(path, name)
    starts = list(re.finditer(begin, text, re.M))
    ends = list(re.finditer(end, text, re.M))
    if len(starts) != 1 or len(ends) != 1 or ends[0].start() < starts[0].end():
        raise ValueError(f"{path}: expected one generated block {name!r} (its begin and end markers)")
    return starts[0].end(), ends[0].start()


def read_block(text: str, path: str, name: str) -> str:
    """The current content of block ``name`` in ``text`` (the content of file ``path``)."""
    a, b = _span(text, path, name)
    return text[a:b]


def replace_block(text: str, path: str, name: str, body: str) -> str:
    """``text`` with block ``name`` replaced by ``body`` (a Python file's block is indented
    like its begin marker)."""
    a, b = _span(text, path, name)
    if path.endswith(".py"):
        line_start = text.rfind("\n", 0, a - 1) + 1
        indent = re.match(r"[ \t]*", text[line_start:a]).group(0)
        body = "".join(indent + line if line.strip() else line for line in body.splitlines(keepends=True))
    return text[:a] + body + text[b:]


def stale_blocks(root: Path = ROOT) -> list[str]:
    """``"path: name"`` of every block whose text differs from its renderer's."""
    stale = []
    for block in BLOCKS:
        text = (root / block.path).read_text()
        if read_block(text, block.path, block.name) != _indented(text, block):
            stale.append(f"{block.path}: {block.name}")
    return stale


def _indented(text: str, block: Block) -> str:
    return read_block(replace_block(text, block.path, block.name, block.render()), block.path, block.name)


def update_all(root: Path = ROOT) -> list[str]:
    """Rewrite every block from its renderer; returns the ``"path: name"`` of those that changed."""
    changed = []
    for block in BLOCKS:
        path = root / block.path
        text = path.read_text()
        new = replace_block(text, block.path, block.name, block.render())
        if new != text:
            path.write_text(new)
            changed.append(f"{block.path}: {block.name}")
    return changed
