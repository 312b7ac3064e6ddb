"""The documentation: a README that fits on a screen or two, a user guide under docs/.

* README.md has at most 300 lines and keeps the two set-up commands CI relies on;
* every page under docs/ is reachable from README.md by relative links, and every relative link in
  README.md and docs/**/*.md points at a file or directory that exists (anchors are not checked);
* every ``uavplan`` command the README showed in a code block before it was cut down to one page (2026-12-21) is
  still documented in README.md or a docs page;
* every ``uavplan ...`` line in a code block of README.md and docs/**/*.md is accepted by the real
  CLI parser (``uavplan.app.cli.build_parser``): parsed, never run.

Fast (no planning): text, regular expressions and argparse only.
"""

from __future__ import annotations

import contextlib
import io
import re
import shlex
from collections import deque
from pathlib import Path
from urllib.parse import unquote

import pytest

from uavplan.app.cli import COMMANDS, build_parser

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
DOCS = ROOT / "docs"
MAX_README_LINES = 300

# The two set-up commands, byte for byte (.ci/run runs the second one from a fresh clone, mypy and ruff between its
# install and its tests).
INSTALL_AND_RUN = "python3 -m venv .venv && .venv/bin/pip install . && .venv/bin/uavplan plan --out uavplan-out"
TEST_COMMAND = "python3 -m venv .venv && .venv/bin/pip install -q '.[test]' && .venv/bin/python -m pytest -q"

# Every command line in a code block of the README before it was cut down (git show <that commit>:README.md:
# lines starting with "uavplan " or containing ".venv/bin/uavplan ", continuation lines joined,
# trailing "# comments" removed; the two lines of printed output left out). Each must still be
# documented somewhere in README.md or docs/.
OLD_README_COMMANDS = [
    "python3 -m venv .venv && .venv/bin/pip install . && .venv/bin/uavplan plan --out uavplan-out",
    "uavplan scenario --preset paper > my.toml",
    "uavplan plan my.toml --out run1",
    "uavplan plan my.toml --out run2 --params my_plane.parm",
    "uavplan plan examples/small_uav.toml --out run3",
    "uavplan plan my.toml --out run4 --method paper",
    "uavplan export run1/result.json --format wpl --autopilot ardupilot --frame amsl -o m.waypoints",
    "uavplan upload run1/mission.plan --connect udpin:127.0.0.1:14550",
    "uavplan download --connect udpin:127.0.0.1:14550 -o onboard.waypoints",
    "uavplan check run1/mission.plan --scenario my.toml --params my_plane.parm --out chk",
    "uavplan check run1/mission.plan --scenario my.toml --wind-error 2,0 --out chk2",
    "uavplan wind --connect udpin:127.0.0.1:14550",
    "uavplan plan my.toml --wind-from udpin:127.0.0.1:14550 --out run5",
    "uavplan sweep my_sweep.toml --out sweep1",
    "uavplan reproduce --out repro",
    "uavplan bench",
    "uavplan plan examples/ais_voyage.toml --out voyage",
    "uavplan sim-vehicle --scenario examples/small_uav.toml --speedup 10 &",
    "uavplan fly uavplan-out/mission.plan --scenario examples/small_uav.toml "
    "--connect udpin:127.0.0.1:14550 --arm --on-time --out uavplan-fly",
]

_FENCE = re.compile(r"^\s*(```|~~~)")
_LINK = re.compile(r"\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
_REFERENCE = re.compile(r"^\s*\[[^\]]+\]:\s*<?(\S+?)>?(?:\s|$)", re.MULTILINE)
_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")
_COMMENT = re.compile(r"(^|\s)#.*$")
# A line of printed output that happens to start with "uavplan" (the summary's "uavplan plan — method
# fast, ...", a benchmark's "uavplan plan --no-check, default, fresh process: ...").
_OUTPUT = re.compile(r" — |, |: ")
_SHELL_OPERATORS = {"&&", "||", "|", ";", "&", ">", ">>", "<", "2>", "2>&1", "&>"}


def _pages() -> list[Path]:
    return [README, *sorted(DOCS.rglob("*.md"))]


def _rel(path: Path) -> str:
    return str(path.relative_to(ROOT))


def _prose(text: str) -> str:
    """The text without fenced code blocks and inline code spans (a link there is not a link)."""
    kept, in_code = [], False
    for line in text.split("\n"):
        if _FENCE.match(line):
            in_code = not in_code
            continue
        if not in_code:
            kept.append(line)
    return re.sub(r"`[^`\n]*`", "", "\n".join(kept))


def _links(page: Path) -> list[tuple[str, Path]]:
    """(target as written, the path it resolves to) of every relative link and image of a page."""
    text = _prose(page.read_text(encoding="utf-8"))
    out = []
    for target in [*_LINK.findall(text), *_REFERENCE.findall(text)]:
        if target.startswith("#") or _SCHEME.match(target):
            continue
        path = unquote(target.split("#", 1)[0].split("?", 1)[0])
        if path:
            out.append((target, (page.parent / path).resolve()))
    return out


def _code_lines(page: Path) -> list[tuple[int, str]]:
    """(line number, logical line) inside fenced code blocks, backslash continuations joined."""
    out, in_code, pending, start = [], False, None, 0
    for number, line in enumerate(page.read_text(encoding="utf-8").split("\n"), 1):
        if _FENCE.match(line):
            in_code, pending = not in_code, None
            continue
        if not in_code:
            continue
        if pending is None:
            pending, start = line.strip(), number
        else:
            pending += " " + line.strip()
        if pending.endswith("\\"):
            pending = pending[:-1].rstrip()
            continue
        out.append((start, pending))
        pending = None
    return out


def _cli_argv(line: str) -> list[str] | None:
    """The arguments after ``uavplan`` of a command line, or None if the line is no uavplan command."""
    line = _COMMENT.sub("", line).strip()
    if line.startswith("uavplan "):
        rest = line[len("uavplan "):]
    elif ".venv/bin/uavplan " in line:
        rest = line.split(".venv/bin/uavplan ", 1)[1]
    else:
        return None
    if _OUTPUT.search(line):
        return None
    argv = []
    for token in shlex.split(rest):
        if token in _SHELL_OPERATORS or token.startswith((">", "<", "|")):
            break
        argv.append(token)
    return argv


def _commands() -> list[tuple[str, list[str]]]:
    found = []
    for page in _pages():
        for number, line in _code_lines(page):
            argv = _cli_argv(line)
            if argv is not None:
                found.append((f"{_rel(page)}:{number}: {line}", argv))
    return found


def _normalised(text: str) -> str:
    return " ".join(text.replace("\\\n", " ").split())


def test_readme_fits_on_a_screen_or_two():
    lines = README.read_text(encoding="utf-8").count("\n")
    assert lines <= MAX_README_LINES, f"README.md has {lines} lines (at most {MAX_README_LINES}): move text to docs/"


def test_readme_keeps_the_set_up_commands():
    lines = README.read_text(encoding="utf-8").split("\n")
    assert INSTALL_AND_RUN in lines
    assert TEST_COMMAND in lines
    # .ci/run runs the README's test command: its install, then (type-check and lint between) its tests
    install, tests = TEST_COMMAND.rsplit(" && ", 1)
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8").split("\n")
    assert install in ci and tests in ci and ci.index(install) < ci.index(tests), \
        ".ci/run no longer runs the README's test command"


def test_every_relative_link_resolves():
    dead = [f"{_rel(page)}: ({target})" for page in _pages() for target, path in _links(page) if not path.exists()]
    assert not dead, "links to files that do not exist:\n" + "\n".join(dead)


def test_every_docs_page_is_reachable_from_the_readme():
    seen, queue = {README.resolve()}, deque([README.resolve()])
    while queue:
        page = queue.popleft()
        for _, path in _links(page):
            if path.suffix == ".md" and path.is_file() and path not in seen and ROOT in path.parents:
                seen.add(path)
                queue.append(path)
    orphans = [_rel(p) for p in sorted(DOCS.rglob("*.md")) if p.resolve() not in seen]
    assert not orphans, "docs pages no link from README.md leads to: " + ", ".join(orphans)


def test_the_old_readme_commands_are_still_documented():
    corpus = "\n".join(_normalised(p.read_text(encoding="utf-8")) for p in _pages())
    missing = [c for c in OLD_README_COMMANDS if _normalised(c) not in corpus]
    assert not missing, "commands the README used to show, documented nowhere now:\n" + "\n".join(missing)


def test_the_command_lines_are_found():
    commands = _commands()
    assert len(commands) >= len(OLD_README_COMMANDS), [where for where, _ in commands]
    shown = {argv[0] for _, argv in commands if argv}
    assert not set(COMMANDS) - shown, f"subcommands without an example in a code block: {sorted(set(COMMANDS) - shown)}"


@pytest.mark.parametrize("where, argv", [pytest.param(w, a, id=w.split(": ", 1)[0]) for w, a in _commands()])
def test_a_documented_command_line_parses(where, argv):
    err, code = io.StringIO(), 0
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            build_parser().parse_args(argv)
        except SystemExit as exc:  # argparse's verdict on a bad line (0 for --help / --version)
            code = exc.code
    assert code == 0, f"{where}\n  uavplan {' '.join(argv)}\n  {err.getvalue().strip()}"


def test_the_user_docs_speak_of_the_product_not_its_history():
    """No development history in README.md or docs/: issue numbers and work sessions belong in git and in
    CHANGELOG.md, not in what a user reads."""
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
    found = [f"{p.relative_to(ROOT)}:{n}: {line.strip()[:80]}" for p in pages
             for n, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
             if re.search(r"\b(issue|stop) [0-9]+", line, re.IGNORECASE)]
    assert not found, "\n".join(found)
    assert (ROOT / "CHANGELOG.md").is_file()
