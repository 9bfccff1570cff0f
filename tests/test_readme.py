"""The README is short and starts with the two set-up commands; no relative link in it or in docs/ is broken.

`mkdocs build --strict` (scripts/test.sh) checks the site as MkDocs renders it. These tests hold the README, which is
not part of the site, to the same links, and keep the promises the README makes (its length, its two commands, CI
running the second one) without needing MkDocs.
"""

from __future__ import annotations

import re
import unicodedata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
MAX_README_LINES = 200  # issue 15: "a README of at most ~200 lines"
SETUP_COMMANDS = ["bash scripts/demo.sh", "bash scripts/test.sh"]

# [text](target) and ![alt](target), with an optional "title"; targets have no spaces in these files
_LINK = re.compile(r"!?\[(?:[^\]\[]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
_FENCE = re.compile(r"^\s*(```|~~~)")


def _prose(text: str) -> list[str]:
    """The lines outside fenced code blocks, with inline code removed (a link in code is not a link)."""
    lines, fence = [], False
    for line in text.splitlines():
        if _FENCE.match(line):
            fence = not fence
            continue
        lines.append("" if fence else re.sub(r"`+[^`]*`+", "", line))
    return lines


def _slug(heading: str) -> str:
    """The anchor MkDocs (Python-Markdown's toc) gives a heading: markup dropped, lower case, words joined by '-'."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link keeps its text
    text = re.sub(r"[`*]|<[^>]+>", "", text).replace("&", "").strip()
    text = unicodedata.normalize("NFKD", text).encode("ascii", "ignore").decode("ascii")
    text = re.sub(r"[^\w\s-]", "", text).strip().lower()
    return re.sub(r"[-\s]+", "-", text)


def _anchors(path: Path) -> set[str]:
    seen: dict[str, int] = {}
    anchors = set()
    fence = False
    for line in path.read_text(encoding="utf-8").splitlines():
        if _FENCE.match(line):
            fence = not fence
        m = None if fence else re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line)
        if m:
            slug = _slug(m.group(1))
            n = seen.get(slug, 0)
            seen[slug] = n + 1
            anchors.add(slug if n == 0 else f"{slug}_{n}")
    return anchors


def _markdown_files() -> list[Path]:
    return [README, *sorted(DOCS.rglob("*.md"))]


def _links(path: Path) -> list[tuple[int, str]]:
    return [(i, m.group(1)) for i, line in enumerate(_prose(path.read_text(encoding="utf-8")), 1)
            for m in _LINK.finditer(line)]


def _broken(path: Path, target: str, root: Path = ROOT) -> str | None:
    """Why a relative link from `path` does not resolve, or None when it does (web links are not followed)."""
    if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.I):
        return None
    name, _, anchor = target.partition("#")
    dest = (path.parent / name).resolve() if name else path
    docs = root / "docs"
    inside = docs if path.is_relative_to(docs) else root  # the site cannot link out of docs/
    if not dest.is_relative_to(inside):
        return f"points outside {inside.relative_to(root.parent)}/"
    if not dest.exists():
        return "no such file"
    if anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
        return f"no heading with the anchor #{anchor} in {dest.relative_to(root)}"
    return None


def _nav_pages() -> list[str]:
    """The pages the nav of mkdocs.yml lists (`- Title: path.md` or `- path.md`)."""
    text = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    nav = text[text.index("\nnav:"):]
    return re.findall(r"^\s*-\s+(?:[^\n]*?:\s+)?([\w./-]+\.md)\s*$", nav, re.M)


def test_readme_is_short():
    n = len(README.read_text(encoding="utf-8").splitlines())
    assert n <= MAX_README_LINES, f"README.md has {n} lines: move detail to a page in docs/"


def test_readme_starts_with_the_two_setup_commands():
    text = README.read_text(encoding="utf-8")
    setup = text.index("## Set-up")
    assert setup < text.index("## Quick start")
    block = re.search(r"```sh\n(.*?)```", text[setup:], re.S).group(1)
    commands = [line.split("#")[0].strip() for line in block.splitlines() if line.strip()]
    assert commands == SETUP_COMMANDS
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert "bash scripts/test.sh" in ci  # CI runs the README's test command


def test_quick_start_goes_simulated_vehicle_then_sitl_then_real_quad():
    text = README.read_text(encoding="utf-8")
    quick = text[text.index("## Quick start"):]
    order = [quick.index(s) for s in ("pvtol demo", "pvtol sitl", "pvtol mocap-bridge", "--mavlink udpin:")]
    assert order == sorted(order)


def test_the_test_script_builds_the_docs_strictly():
    lines = (ROOT / "scripts" / "test.sh").read_text(encoding="utf-8").splitlines()
    build = [line for line in lines if "mkdocs build" in line and not line.lstrip().startswith("#")]
    assert len(build) == 1 and "--strict" in build[0]
    # a failure must fail the run: errexit on, the step neither silenced (--quiet hides the warnings from --strict)
    # nor excused
    assert "set -euo pipefail" in lines and not re.search(r"\|\||--quiet|\s-q\b|;\s*true", build[0])
    pytest_line = next(i for i, line in enumerate(lines) if "-m pytest" in line)
    assert lines.index(build[0]) < pytest_line


@pytest.mark.parametrize("path", _markdown_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(path):
    broken = [f"{path.relative_to(ROOT)}:{i}: ({target}) {why}" for i, target in _links(path)
              if (why := _broken(path, target))]
    assert not broken, "\n".join(broken)


def test_the_link_check_catches_what_it_must(tmp_path):
    page = tmp_path / "docs" / "a" / "page.md"
    page.parent.mkdir(parents=True)
    page.write_text("# A page: `pvtol fly` & more\n\n## Twice\n\n## Twice\n", encoding="utf-8")
    assert _anchors(page) == {"a-page-pvtol-fly-more", "twice", "twice_1"}
    (tmp_path / "README.md").write_text("# Readme\n", encoding="utf-8")

    def broken(target):
        return _broken(page, target, root=tmp_path)

    assert broken("#twice_1") is None and broken("page.md#a-page-pvtol-fly-more") is None
    assert "anchor #nope" in broken("page.md#nope")
    assert "no such file" in broken("other.md")
    assert "outside" in broken("../../README.md")  # exists, but the site cannot reach it
    assert broken("https://example.org/x.md") is None
    assert _broken(tmp_path / "README.md", "docs/a/page.md#twice", root=tmp_path) is None
    assert _links(page) == []
    page.write_text("see [x](a.md) and ![f](../fig.png \"t\"), not `[y](b.md)`:\n```\n[z](c.md)\n```\n")
    assert _links(page) == [(1, "a.md"), (1, "../fig.png")]


def _markdown_pitfalls(text: str) -> list[str]:
    """What GitHub renders but MkDocs' Python-Markdown does not: a list straight after a paragraph line (it stays
    part of the paragraph), a nested item or a fence indented 1-3 spaces (Python-Markdown nests by 4), a fence with
    text right after it, and Markdown inside a raw <details> block without `markdown="1"`."""
    found, fence, prev = [], False, ""
    for i, line in enumerate(text.splitlines(), 1):
        stripped = line.lstrip()
        indent = len(line) - len(stripped)
        if stripped.startswith(("```", "~~~")):
            if 0 < indent < 4:
                found.append(f"{i}: fence indented {indent} spaces (use 4 inside a list item)")
            fence = not fence
        elif fence:
            pass
        elif re.match(r"(\d+\.|[-*]) ", line) and prev.strip() and not re.match(r"\s*(\d+\.|[-*]) |#|\s", prev):
            found.append(f"{i}: list right after a paragraph line (add a blank line)")
        elif re.match(r" {1,3}[-*] ", line):
            found.append(f"{i}: nested list item indented {indent} spaces (use 4)")
        elif prev.strip().startswith("```") and not fence and line.strip() and prev.strip() == "```":
            found.append(f"{i}: text right after a fence (add a blank line)")
        elif stripped.startswith("<details") and 'markdown="1"' not in stripped:
            found.append(f'{i}: <details> without markdown="1"')
        prev = line
    return found


@pytest.mark.parametrize("path", sorted(DOCS.rglob("*.md")), ids=lambda p: str(p.relative_to(ROOT)))
def test_pages_render_in_mkdocs_as_on_github(path):
    assert not _markdown_pitfalls(path.read_text(encoding="utf-8")), "\n".join(_markdown_pitfalls(path.read_text()))


def test_the_pitfall_check_catches_what_it_must():
    gfm_only = "Text:\n- item\n\n- a\n  - nested\n\n- b\n\n  ```sh\n  x\n  ```\nafter\n"
    assert _markdown_pitfalls(gfm_only) == [
        "2: list right after a paragraph line (add a blank line)", "5: nested list item indented 2 spaces (use 4)",
        "9: fence indented 2 spaces (use 4 inside a list item)",
        "11: fence indented 2 spaces (use 4 inside a list item)", "12: text right after a fence (add a blank line)"]
    assert _markdown_pitfalls("<details><summary>s</summary>\n") == ['1: <details> without markdown="1"']
    both = '## Head\n- item\n    - nested\n\n    ```sh\n    x\n    ```\n\n<details markdown="1">\n'
    assert _markdown_pitfalls(both) == []


def test_every_page_is_in_the_nav_and_every_nav_entry_exists():
    nav = _nav_pages()
    pages = {str(p.relative_to(DOCS)) for p in DOCS.rglob("*.md")}
    assert "reference/configuration.md" in nav  # generated by scripts/gen_config_reference.py
    assert len(nav) == len(set(nav)), "a page listed twice in the nav"
    assert pages - set(nav) == set(), "pages missing from mkdocs.yml's nav"
    assert set(nav) - pages == set(), "nav entries without a page"
