"""The README and docs/*.md run as written.

Every ```python block runs in a fresh interpreter (a subprocess) whose working directory is an empty
temporary folder; a failure names the markdown file and the block's line, and the traceback points
into the markdown file itself. A block is skipped only when the line right above its fence is
``<!-- skip: REASON -->`` with a reason. Bash blocks are not run (some of their commands take
hours): every ``python evaluate.py ...`` and ``python train.py ...`` command they show (``\\``
continuations joined, comments dropped) is parsed by the script's own parser, which also checks the
values (method names, label kinds, ...).
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^(`{3,})\s*([\w+-]*)\s*$")
SKIP = re.compile(r"^<!--\s*skip\b(.*?)-->$")
SHELLS = ("bash", "sh", "shell", "console")
# runs a block with its own file name and line numbers, so a traceback points into the markdown file
RUNNER = (
    "import sys\n"
    "path, line = sys.argv[1], int(sys.argv[2])\n"
    "code = compile('\\n' * (line - 1) + sys.stdin.read(), path, 'exec')\n"
    "exec(code, {'__name__': '__main__'})\n"
)
README_COMMANDS = (
    "pip install -e . && python evaluate.py --quick --out runs/quick",
    "pip install -e '.[dev]' && python -m pytest",
)


@dataclass(frozen=True)
class Block:
    """One fenced code block: the file, the line of its first code line, its language and text."""

    path: Path
    line: int
    lang: str
    code: str
    skip: str | None  # the reason given in a skip comment above the fence, else None

    @property
    def where(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.line}"


def blocks(path: Path) -> list[Block]:
    """The fenced code blocks of a markdown file, in order."""
    lines = path.read_text().splitlines()
    out, i = [], 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        ticks, lang = m.group(1), m.group(2).lower()
        above = lines[i - 1].strip() if i else ""
        skip = SKIP.match(above)
        end = i + 1
        while end < len(lines) and lines[end].strip() != ticks:
            end += 1
        if end == len(lines):
            raise AssertionError(f"{path.relative_to(ROOT)}:{i + 1}: a code fence is never closed")
        reason = skip.group(1).strip(" :") if skip else None
        out.append(Block(path, i + 2, lang, "\n".join(lines[i + 1 : end]) + "\n", reason))
        i = end + 1
    return out


ALL = [b for page in PAGES for b in blocks(page)]
PYTHON = [b for b in ALL if b.lang in ("python", "py")]
SHELL = [b for b in ALL if b.lang in SHELLS]


def _env() -> dict[str, str]:
    env = dict(os.environ, MPLBACKEND="Agg", SDL_VIDEODRIVER="dummy")
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH", "")) if p)
    return env


@pytest.mark.parametrize("block", PYTHON, ids=[b.where for b in PYTHON])
def test_python_block_runs(block: Block, tmp_path: Path) -> None:
    if block.skip is not None:
        pytest.skip(f"{block.where}: {block.skip}")
    proc = subprocess.run(
        [sys.executable, "-c", RUNNER, str(block.path), str(block.line)],
        input=block.code,
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=_env(),
        timeout=300,
    )
    if proc.returncode != 0:
        pytest.fail(f"{block.where}: the python block failed (exit {proc.returncode})\n{proc.stderr[-6000:]}")


def test_skips_give_a_reason() -> None:
    bare = [b.where for b in PYTHON if b.skip == ""]
    assert not bare, f"a <!-- skip: REASON --> comment needs its reason: {bare}"


def commands(block: Block) -> list[list[str]]:
    """The command lines of a shell block as argument lists: continuations joined, comments dropped,
    split at ``&&``, ``;`` and ``|``."""
    text = block.code.replace("\\\n", " ")
    out = []
    for line in text.splitlines():
        words = shlex.split(line, comments=True)
        current: list[str] = []
        for word in [*words, "&&"]:
            if word in ("&&", ";", "|", "||"):
                if current:
                    out.append(current)
                current = []
            else:
                current.append(word)
    return out


def script_commands() -> list[tuple[str, str, list[str]]]:
    """(where, script, argv) of every ``python evaluate.py`` / ``python train.py`` command shown."""
    found = []
    for block in SHELL:
        for argv in commands(block):
            if len(argv) >= 2 and argv[0] in ("python", "python3") and argv[1] in ("evaluate.py", "train.py"):
                found.append((block.where, argv[1], argv[2:]))
    return found


SCRIPTS = script_commands()


@pytest.mark.parametrize(
    "where,script,argv", SCRIPTS, ids=[f"{w} {s} {' '.join(a)[:60]}" for w, s, a in SCRIPTS]
)
def test_shown_command_parses(where: str, script: str, argv: list[str]) -> None:
    try:
        if script == "evaluate.py":
            from bookplace.commands.evaluate import parse_args

            parse_args(argv)
        else:
            from bookplace.commands.flags import dataclass_values
            from bookplace.commands.train import SUBCOMMANDS, _parser

            ns = _parser().parse_args(argv)
            cls = SUBCOMMANDS[ns.command]
            cls(**dataclass_values(ns, cls))
    except SystemExit as e:  # argparse: --help exits 0, a bad flag 2
        if e.code not in (0, None):
            pytest.fail(f"{where}: `python {script} {' '.join(argv)}` does not parse (exit {e.code})")
    except ValueError as e:
        pytest.fail(f"{where}: `python {script} {' '.join(argv)}` is refused: {e}")


def test_the_docs_show_commands_of_both_scripts() -> None:
    assert {s for _, s, _ in SCRIPTS} == {"evaluate.py", "train.py"}


def test_readme_is_short_and_starts_with_the_two_commands() -> None:
    readme = ROOT / "README.md"
    assert len(readme.read_text().splitlines()) <= 200
    first = blocks(readme)[0]
    shown = [line.split("#")[0].strip() for line in first.code.splitlines() if line.strip()]
    assert first.lang == "bash" and shown == list(README_COMMANDS), shown


def test_the_methods_page_names_every_registered_policy() -> None:
    from bookplace import available_policies

    text = (ROOT / "docs" / "methods.md").read_text()
    missing = [name for name in available_policies() if f"`{name}`" not in text]
    assert not missing, f"docs/methods.md does not describe {missing}"


def anchors(page: Path) -> set[str]:
    """The anchors GitHub gives a page's headings: lower case, punctuation dropped, spaces to '-'."""
    out = set()
    for line in page.read_text().splitlines():
        if line.startswith("#"):
            heading = line.lstrip("#").strip().replace("`", "").lower()
            out.add(re.sub(r"[^\w\- ]", "", heading).replace(" ", "-"))
    return out


def test_relative_links_and_their_anchors_resolve() -> None:
    link = re.compile(r"\]\(([^)\s]+)\)|^\[[^\]]+\]:\s*(\S+)", re.M)
    broken = []
    for page in PAGES:
        for inline, reference in link.findall(page.read_text()):
            target = inline or reference
            if "://" in target or target.startswith("mailto:"):
                continue
            path, _, anchor = target.partition("#")
            file = (page.parent / path) if path else page
            if not file.exists():
                broken.append(f"{page.relative_to(ROOT)} -> {target} (no such file)")
            elif anchor and file.suffix == ".md" and anchor not in anchors(file):
                broken.append(f"{page.relative_to(ROOT)} -> {target} (no such heading)")
    assert not broken, broken
