"""The README's command block lists every option of every command (issue 23, item 8), and the
help texts speak of the class of plants."""

import re
from pathlib import Path

from orchestration.cli import build_parser

ROOT = Path(__file__).resolve().parent.parent
COMMON = {"--help", "--quiet", "--verbose", "--fmu-log"}
"""Options of every command, in the paragraph after the block."""


def _subcommands():
    parser = build_parser()
    action = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    return parser, action.choices


def test_the_command_block_lists_every_option_of_every_command():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    start = text.index("## Command line")
    block = text[text.index("```text", start):text.index("```", text.index("```text", start) + 7)]
    _, commands = _subcommands()
    for name, parser in commands.items():
        lines = [line for line in block.splitlines() if line.startswith(f"adcosim {name} ") or line == f"adcosim {name}"]
        assert lines, f"no line for adcosim {name}"
        # a command's entry: its lines and their indented continuations
        entry, taking = [], False
        for line in block.splitlines():
            if line.startswith("adcosim "):
                taking = line.split()[1] == name
            if taking:
                entry.append(line)
        shown = set(re.findall(r"--[a-z][a-z-]*", "\n".join(entry)))
        options = {max(a.option_strings, key=len) for a in parser._actions if a.option_strings} - COMMON
        assert options <= shown, f"adcosim {name}: the README's block lacks {sorted(options - shown)}"
    for option in sorted(COMMON - {"--help"}):
        assert f"`{option}" in text[start:text.index("## Python API")], option


def test_help_speaks_of_the_class_and_of_what_compare_compares():
    parser, commands = _subcommands()
    assert "class" in parser.description and "m channels" in parser.description
    compare = commands["compare"].format_help()
    assert "shaped" in compare and "PD controller of the same" in " ".join(compare.split())
