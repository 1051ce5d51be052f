"""Every public command, option and case key is documented."""

import argparse
from pathlib import Path

from cases.spec import all_keys
from compare.cli import build_parser

ROOT = Path(__file__).resolve().parent.parent


def documented_text() -> str:
    parts = [(ROOT / "README.md").read_text()]
    parts += [p.read_text() for p in sorted((ROOT / "docs").glob("*.md"))]
    return "\n".join(parts)


def test_every_command_and_option_is_documented():
    text = documented_text()
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    missing = []
    for name, p in sub.choices.items():
        if f"sphgrid {name}" not in text:
            missing.append(f"sphgrid {name}")
        for action in p._actions:
            for opt in action.option_strings:
                if opt.startswith("--") and opt != "--help" and opt not in text:
                    missing.append(f"sphgrid {name} {opt}")
    assert missing == []


def test_every_case_key_is_documented():
    text = (ROOT / "docs" / "cases.md").read_text()
    assert [k for k in all_keys() if f"`{k}`" not in text] == []


def test_case_key_tables_are_current():
    from tool_modules import load_tool

    mod = load_tool("cases_doc")
    text = (ROOT / "docs" / "cases.md").read_text()
    assert mod.key_tables() in text, "run: python tools/cases_doc.py"
