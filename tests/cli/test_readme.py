"""The README's command list is the command line: the verbs of ``drumflow --help``, options that exist."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

from drumflow.cli import _parser

README = (Path(__file__).resolve().parents[2] / "README.md").read_text()


def _command_block() -> str:
    section = README[README.index("## Command line"):]
    m = re.search(r"```\n(.*?)```", section, flags=re.S)
    assert m, "no command block under '## Command line'"
    return m.group(1)


def _readme_verbs() -> dict[str, str]:
    """verb -> its README text (the verb's line and its continuation lines)."""
    verbs: dict[str, str] = {}
    current = None
    for line in _command_block().splitlines():
        m = re.match(r"drumflow ([a-z][a-z-]*)", line)
        if m:
            current = m.group(1)
            verbs[current] = verbs.get(current, "") + line + "\n"
        elif line.startswith(" ") and current:
            verbs[current] += line + "\n"
    return verbs


def _help_verbs() -> set[str]:
    out = subprocess.run([sys.executable, "-m", "drumflow.cli", "--help"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    m = re.search(r"\{([a-z,-]+)\}", out.stdout)  # usage line 'drumflow [-h] {simulate,...}' when metavar is unset
    if m:
        return set(m.group(1).split(","))
    listed = re.findall(r"^    ([a-z][a-z-]+)(?:\s|$)", out.stdout, flags=re.M)  # the VERB list
    assert listed, out.stdout
    return set(listed)


def test_readme_lists_exactly_the_verbs_of_drumflow_help():
    assert set(_readme_verbs()) == _help_verbs()


def test_readme_options_exist_on_their_verbs():
    sub = _parser()._subparsers._group_actions[0].choices
    for verb, text in _readme_verbs().items():
        known = {s for a in sub[verb]._actions for s in a.option_strings}
        used = set(re.findall(r"(?<![\w-])(--[a-z][a-z-]*)", text))
        assert used <= known, (verb, sorted(used - known))
