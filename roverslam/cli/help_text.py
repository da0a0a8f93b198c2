"""How ``--help`` reads: plain text at any terminal width, metavars that name a value's type.

- A definition list (Arguments, Options, Commands) keeps its help column at least
  ``MIN_HELP_COLUMN`` characters wide: where the terms leave less, each help text goes on the
  line below its term, indented, instead of being squeezed beside it.
- Text wraps at spaces (and after the commas of a list without spaces), never inside a
  hyphenated name (``ekf-all-fej``) or default (``slip-model``), so a variant's name is never
  split into two that look like others.
- A repeatable option shows its element's type (``--assert <str>``, not ``<list[str]>``), a
  bounded number its type alone (``<int>``: the bound is in the help's brackets), and a flag
  no metavar at all.
- A command's line in a group's list is its first sentence (an abbreviation such as
  ``Fig.`` or ``e.g.`` does not end it), cut at a word with ``...`` only when it does not fit.

Installed by ``install(command)`` on the application's click command tree (roverslam/cli/app.py).
"""

from __future__ import annotations

import re
import textwrap
from pathlib import Path
from typing import Any, get_args

from typer.core import TyperGroup, TyperOption

try:  # Typer >= 0.20 carries its own copy of click
    from typer import _click
except ImportError:  # pragma: no cover - older Typer runs on click itself
    import click as _click

MIN_HELP_COLUMN = 40  # characters: below it, a help text goes under its term
_HANG = 6  # indent of a help text put under its term
# "Fig. 2", "Figs. 5", "e.g. x", "i.e. y", "Eq. (3)", "vs. z" do not end a sentence
_ABBREV = re.compile(r"(?:\b(?:Figs?|Eqs?|e\.g|i\.e|vs|cf|etc|No)\.)$")


class _Wrapper(textwrap.TextWrapper):
    """Breaks at spaces and after a comma inside a list without spaces (``dr,ekf,isam2``),
    never at a hyphen or inside a word."""

    def __init__(self, width: int) -> None:
        super().__init__(width, break_on_hyphens=False, break_long_words=False)

    def _split(self, text: str) -> list[str]:
        return [c for c in re.split(r"(\s+|(?<=,)(?=[^\s,]))", text) if c]


def wrap(text: str, width: int) -> list[str]:
    """``text`` wrapped at ``width`` at spaces only; paragraphs (blank-line separated) kept,
    a paragraph led by click's ``\\b`` line kept verbatim."""
    lines: list[str] = []
    for i, para in enumerate(re.split(r"\n\s*\n", text.strip("\n"))):
        if i:
            lines.append("")
        if para.startswith("\b"):
            lines += para.splitlines()[1:]
            continue
        words = re.sub(r"\s*\n\s*", " ", para.strip())  # a line's double spaces kept
        lines += _Wrapper(max(width, 10)).wrap(words) or [""]
    return lines


def first_sentence(text: str) -> str:
    """The first sentence of a help text's first paragraph (abbreviations read through)."""
    para = " ".join(re.split(r"\n\s*\n", text.strip())[0].split())
    for m in re.finditer(r"\.(?=\s|$)", para):
        if not _ABBREV.search(para[: m.end()]):
            return para[: m.end()]
    return para


def short_help(text: str, limit: int) -> str:
    """A command's line in its group's list: its first sentence, cut at a word with ``...``
    when longer than ``limit`` characters."""
    s = first_sentence(text)
    if len(s) <= limit:
        return s
    cut = s[: max(limit - 2, 1)].rsplit(" ", 1)[0].rstrip(" ,;:")
    return cut + "..."


class HelpFormatter(_click.HelpFormatter):
    """click's formatter with the module's wrapping and the help column of at least
    ``MIN_HELP_COLUMN`` characters."""

    def write_text(self, text: str) -> None:
        indent = " " * self.current_indent
        for line in wrap(text, self.width - self.current_indent):
            self.write(f"{indent}{line}\n" if line else "\n")

    def write_dl(self, rows: Any, col_max: int = 30, col_spacing: int = 2) -> None:
        rows = list(rows)
        if not rows:
            return
        first_col = min(max(len(r[0]) for r in rows), col_max) + col_spacing
        beside = self.width - self.current_indent - first_col
        indent = " " * self.current_indent
        for term, help_ in rows:
            self.write(f"{indent}{term}")
            if not help_:
                self.write("\n")
                continue
            if beside >= MIN_HELP_COLUMN:
                hang = self.current_indent + first_col
                lines = wrap(help_, beside)
                if len(term) <= first_col - col_spacing:
                    self.write(" " * (first_col - len(term)) + lines[0] + "\n")
                    lines = lines[1:]
                else:
                    self.write("\n")
            else:  # too narrow beside the terms: the help under its term
                hang = self.current_indent + _HANG
                lines = wrap(help_, self.width - hang)
                self.write("\n")
            for line in lines:
                self.write(f"{' ' * hang}{line}\n" if line else "\n")


class HelpContext(_click.Context):
    formatter_class = HelpFormatter


class HelpGroup(TyperGroup):
    """A Typer group whose list of commands gives each one's ``short_help`` line."""

    def format_commands(self, ctx: Any, formatter: Any) -> None:
        rows = [
            (name, cmd)
            for name in self.list_commands(ctx)
            if (cmd := self.get_command(ctx, name)) is not None and not cmd.hidden
        ]
        if not rows:
            return
        limit = formatter.width - 6 - max(len(name) for name, _ in rows)
        with formatter.section("Commands"):
            formatter.write_dl(
                [(n, c.short_help or short_help(c.help or "", limit)) for n, c in rows]
            )


def _type_name(annotation: Any) -> str:
    if annotation is Path or (isinstance(annotation, type) and issubclass(annotation, Path)):
        return "path"
    return annotation.__name__ if isinstance(annotation, type) else str(annotation)


def plain_metavar(param: Any) -> str | None:
    """The metavar of a repeatable or bounded option, ``None`` where Typer's own reads well
    (a flag, a choice, a plain type, a metavar the command set)."""
    if not isinstance(param, TyperOption) or param.metavar is not None:
        return None
    if param.is_flag or param.count:
        return None
    desc = param.type_descriptor
    if desc.is_choice:
        return None
    if desc.is_list:
        (element,) = get_args(desc.annotation) or (str,)
        return f"<{_type_name(element)}>"
    if desc.is_ranged:
        return f"<{desc.ranged_type_name}>"
    return None


def commands(command: Any) -> Any:
    """``command`` and every command under it (a group's subcommands, recursively)."""
    yield command
    for sub in getattr(command, "commands", {}).values():
        yield from commands(sub)


def install(root: Any) -> None:
    """Every command under ``root``: this module's context (its formatter) and metavars."""
    for cmd in commands(root):
        cmd.context_class = HelpContext
        for p in cmd.params:
            mv = plain_metavar(p)
            if mv is not None:
                p.metavar = mv
