"""``--help`` of every command read as a person reads it at 80 columns: a help column of at
least 40 characters, every bracketed unit of the source texts shown, no type metavar for a
flag or a list, no RST markup (roverslam/cli/help_text.py)."""

from __future__ import annotations

import re

import pytest
import typer
from typer.testing import CliRunner

from roverslam.cli import app, help_text

runner = CliRunner()
SECTIONS = ("Arguments:", "Options:", "Commands:")


def _paths() -> list[list[str]]:
    root = typer.main.get_command(app)

    def walk(cmd, path):
        yield path
        for name, sub in getattr(cmd, "commands", {}).items():
            yield from walk(sub, [*path, name])

    return list(walk(root, []))


def _command(path: list[str]):
    cmd = typer.main.get_command(app)
    for name in path:
        cmd = cmd.commands[name]
    return cmd


def _help(path: list[str], columns: int) -> str:
    res = runner.invoke(
        app, [*path, "--help"], env={"COLUMNS": str(columns)}, terminal_width=columns
    )
    assert res.exit_code == 0, res.output
    return res.output


def help_columns(text: str) -> list[tuple[int, str]]:
    """(start column, line) of every help text line in the Arguments, Options and Commands
    lists: beside its term (after two spaces) or a continuation line (its indent)."""
    out, inside = [], False
    for line in text.splitlines():
        if line and not line[0].isspace():
            inside = line in SECTIONS
            continue
        if not inside or not line.strip():
            continue
        indent = len(line) - len(line.lstrip())
        if indent > 2:
            out.append((indent, line))
            continue
        m = re.search(r"\S {2,}(?=\S)", line[indent:])
        if m:
            out.append((indent + m.end(), line))
    return out


def _source_texts(path: list[str]) -> list[str]:
    cmd = _command(path)
    return [cmd.help or ""] + [getattr(p, "help", None) or "" for p in cmd.params]


PATHS = _paths()


def test_every_command_is_walked() -> None:
    names = {" ".join(p) for p in PATHS}
    assert {"", "bench", "sweep", "config dump", "suite run"} <= names


@pytest.mark.parametrize("columns", [80, 60])
@pytest.mark.parametrize("path", PATHS, ids=lambda p: " ".join(p) or "roverslam")
def test_help_reads_at_the_terminal_width(path: list[str], columns: int) -> None:
    text = _help(path, columns)
    rows = help_columns(text)
    assert rows, text
    narrow = [(columns - c, line) for c, line in rows if columns - c < 40]
    assert not narrow, f"help columns under 40 characters: {narrow}"
    assert max(len(line) for line in text.splitlines()) <= columns
    assert "<bool>" not in text and "list[" not in text and " range>" not in text
    assert "``" not in text
    flat = " ".join(text.split())
    for source in _source_texts(path):
        for unit in re.findall(r"\[[^\]\n]+\]", source):
            assert " ".join(unit.split()) in flat, f"{unit} lost from {' '.join(path)} --help"


@pytest.mark.parametrize("path", PATHS, ids=lambda p: " ".join(p) or "roverslam")
def test_repeatable_options_say_so(path: list[str]) -> None:
    for p in _command(path).params:
        if getattr(p, "multiple", False):
            assert "repeatable" in (p.help or "").lower(), f"{' '.join(path)} {p.opts}"


def test_bench_help_at_80_columns_keeps_names_whole() -> None:
    text = _help(["bench"], 80)
    # a hyphenated variant name or default is never broken at its hyphen
    assert not re.search(r"[a-z]-\n", text)
    assert "--assert <str>" in text
    assert "--synthetic  " in text or "--synthetic\n" in text  # a flag: no metavar


def test_the_formatter_puts_help_under_its_term_when_the_column_is_narrow() -> None:
    f = help_text.HelpFormatter(width=60)
    f.indent()
    term = "--a-very-long-option-name-of-thirty <str>"
    f.write_dl([(term[:30], "word " * 20), ("-x", "short")])
    lines = f.getvalue().splitlines()
    # 60 - 2 - 32 = 26 < 40 beside the terms: every help text below its term, hung at 8
    assert lines[0].strip() == term[:30]
    assert all(line.startswith(" " * 8 + "word") for line in lines[1:3])
    assert lines[-2].strip() == "-x" and lines[-1] == " " * 8 + "short"


def test_wrap_breaks_at_spaces_only() -> None:
    assert help_text.wrap("dr, ekf-all-fej, kiss-icp-noground-odom", 12) == [
        "dr,",
        "ekf-all-fej,",
        "kiss-icp-noground-odom",
    ]
    # a list without spaces breaks after a comma, never inside a name
    assert help_text.wrap("(dr,ekf-all-fej,isam2)", 16) == ["(dr,ekf-all-fej,", "isam2)"]


@pytest.mark.parametrize(
    ("text", "first"),
    [
        ("The rover on a slope (paper Fig. 2). More.", "The rover on a slope (paper Fig. 2)."),
        ("Plot, e.g. Figs. 5-7, then stop. Next.", "Plot, e.g. Figs. 5-7, then stop."),
        ("No full stop", "No full stop"),
    ],
)
def test_first_sentence_reads_through_abbreviations(text: str, first: str) -> None:
    assert help_text.first_sentence(text) == first


def test_short_help_cuts_at_a_word() -> None:
    s = help_text.short_help("Simulate the traverse and render its scans.", 24)
    assert s == "Simulate the traverse..." and len(s) <= 24
