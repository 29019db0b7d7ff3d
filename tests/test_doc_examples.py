"""Every code block of README.md and docs/ does what it says.

- **Python blocks run**, each in a fresh namespace, in a scratch folder (their
  ``out/…`` files land there). A block that goes on from the one before it
  says so on the line above its fence, ``<!-- continues: … -->``, and then
  shares that block's namespace; a block that cannot run here says why,
  ``<!-- not run: … -->``, and is only compiled.
- **Shell blocks are checked against the tools they call**: every
  ``exorehab …`` command is parsed by the command line itself (the command
  exists, every option is known and has its value, no argument is missing
  or extra; a synopsis's ``[--optional value]`` as if given) without running it, every ``make`` target exists in the
  Makefile and every ``tools/…`` script exists.
"""

from __future__ import annotations

import os
import re
import shlex
from dataclasses import dataclass

import pytest
import typer
from conftest import ROOT

PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(
    r"(?:^<!-- (?P<marker>continues|not run): (?P<why>[^\n]*?) -->\n)?^```(?P<lang>\w+)\n(?P<code>.*?)^```",
    re.M | re.S,
)


@dataclass
class Block:
    page: str
    line: int
    lang: str
    code: str
    marker: str | None
    why: str

    def __str__(self) -> str:
        return f"{self.page}:{self.line}"


def blocks(lang: str) -> list[Block]:
    out = []
    for page in PAGES:
        text = page.read_text()
        for m in FENCE.finditer(text):
            if m["lang"] == lang:
                line = text.count("\n", 0, m.start("code"))
                out.append(Block(str(page.relative_to(ROOT)), line, lang, m["code"], m["marker"], m["why"] or ""))
    return out


PY_PAGES = sorted({b.page for b in blocks("python")})


@pytest.mark.parametrize("page", PY_PAGES)
def test_python_blocks_run_as_written(page, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "out").mkdir()
    namespace: dict = {}
    for b in (b for b in blocks("python") if b.page == page):
        code = compile(b.code, str(b), "exec")
        if b.marker == "not run":
            assert b.why, f"{b}: say why the block is not run"
            continue
        if b.marker != "continues":
            namespace = {"__name__": f"doc_{b.line}"}
        try:
            exec(code, namespace)
        except Exception as e:
            raise AssertionError(f"{b}: the block raised {type(e).__name__}: {e}") from e


def test_every_page_with_code_is_checked():
    """The collector sees the blocks (a changed fence syntax would make it see none)."""
    assert len(blocks("python")) >= 11 and len(blocks("bash")) >= 15
    assert {"README.md", "docs/guide.md", "docs/runtime.md", "docs/active.md"} <= set(PY_PAGES)


def _commands(code: str) -> list[list[str]]:
    """The shell commands of a block: continuations joined, comments and prompts dropped, `&&` split."""
    joined = re.sub(r"\\\n\s*", " ", code)
    out: list[list[str]] = []
    for line in joined.splitlines():
        lexer = shlex.shlex(line, posix=True, punctuation_chars=True)
        lexer.whitespace_split = True
        words: list[str] = []
        for token in [*lexer, ";"]:  # comments are dropped by the lexer; ; && | end a command
            if token in (";", "&&", "||", "|", "&"):
                if words:
                    out.append(words)
                words = []
            elif token.strip("[]"):
                words.append(token.strip("[]"))  # a synopsis's [--optional value]: checked as if given
    return out


def _parse(args: list[str]) -> None:
    """Parse `exorehab ARGS` as the command line would, without running the command."""
    from exorehab.cli import app

    cmd = typer.main.get_command(app)
    ctx = cmd.make_context("exorehab", list(args))
    while hasattr(cmd, "resolve_command"):
        rest = [*ctx._protected_args, *ctx.args]
        if not rest:
            break
        name, sub, rest = cmd.resolve_command(ctx, rest)
        ctx = sub.make_context(name, rest, parent=ctx)
        cmd = sub


SHELL = [b for b in blocks("bash") if b.marker != "not run"]


@pytest.mark.parametrize("block", SHELL, ids=str)
def test_shell_blocks_call_commands_that_exist_with_options_they_take(block):
    makefile = (ROOT / "Makefile").read_text()
    for words in _commands(block.code):
        while words and re.fullmatch(r"[A-Z_]+=\S*", words[0]):  # environment assignments
            words = words[1:]
        prog = os.path.basename(words[0])
        if prog == "exorehab":
            try:
                _parse(words[1:])
            except Exception as e:  # the command line's usage errors (typer's own click)
                raise AssertionError(f"{block}: `{shlex.join(words)}`: {e}") from e
        elif prog == "make":
            for target in words[1:]:
                assert re.search(rf"^{re.escape(target)}:", makefile, re.M), f"{block}: no make target {target!r}"
        elif words[0].startswith("tools/"):
            assert (ROOT / words[0]).is_file(), f"{block}: no {words[0]}"
