"""The documentation stands alone: every relative link in README.md and docs/ resolves, nothing points outside."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def github_slug(heading: str) -> str:
    """The anchor GitHub gives a Markdown heading: its rendered text in lower case, punctuation but ``-`` and ``_``
    dropped, spaces to dashes. Emphasis markers are not rendered, so they go; the text of a code span and an
    underscore inside a word (GitHub does not read it as emphasis) stay."""
    parts = re.split(r"(`[^`]*`)", heading.strip())
    rendered = []
    for part in parts:
        if part.startswith("`") and part.endswith("`") and len(part) > 1:
            rendered.append(part[1:-1])
        else:
            rendered.append(re.sub(r"(?<![^\W_])_|_(?![^\W_])", "", part.replace("*", "")))
    text = re.sub(r"[^\w\- ]", "", "".join(rendered).lower())
    return text.replace(" ", "-")


def anchors(document: Path) -> set[str]:
    headings = [line.lstrip("#").strip() for line in document.read_text().splitlines() if re.match(r"#{1,6} ", line)]
    return {github_slug(h) for h in headings}


def relative_links(document: Path) -> list[str]:
    text = re.sub(r"```.*?```", "", document.read_text(), flags=re.S)  # links inside code are not links
    text = re.sub(r"`[^`\n]*`", "", text)
    return [link for link in LINK.findall(text) if not re.match(r"^[a-z]+:", link)]


@pytest.mark.parametrize("document", DOCUMENTS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(document):
    broken = []
    for link in relative_links(document):
        path, _, anchor = link.partition("#")
        target = (document.parent / path).resolve() if path else document
        if not target.exists():
            broken.append(link)
        elif anchor and target.suffix == ".md" and anchor not in anchors(target):
            broken.append(f"{link} (no such heading)")
        elif ROOT not in target.parents and target != ROOT:
            broken.append(f"{link} (outside the repository)")
    assert not broken, f"{document.relative_to(ROOT)}: {broken}"


def test_nothing_points_outside_the_repository():
    offenders = []
    for path in [*DOCUMENTS, *sorted((ROOT / "sb3_ma3po").rglob("*.py"))]:
        for number, line in enumerate(path.read_text().splitlines(), 1):
            if re.search(r"\bshared/(SPEC|ANCHORS|STYLE)|\.\./shared", line):
                offenders.append(f"{path.relative_to(ROOT)}:{number}")
    assert not offenders, offenders


def test_the_link_checker_catches_a_broken_link(tmp_path):
    document = tmp_path / "doc.md"
    document.write_text("# A title\n[ok](doc.md#a-title) [gone](missing.md) [bad anchor](doc.md#nope) `[code](x.md)`\n")
    assert relative_links(document) == ["doc.md#a-title", "missing.md", "doc.md#nope"]
    assert anchors(document) == {"a-title"}


@pytest.mark.parametrize(
    ("heading", "anchor"),
    [
        ("A learned bonus (`intrinsic_offset_lr`)", "a-learned-bonus-intrinsic_offset_lr"),
        ("**Where it stands**, in short", "where-it-stands-in-short"),
        ("_Emphasis_ and a snake_case word", "emphasis-and-a-snake_case-word"),
        ("Hopper 3x1: 1M / 2M", "hopper-3x1-1m--2m"),
    ],
)
def test_github_slug_follows_githubs_anchors(heading, anchor):
    assert github_slug(heading) == anchor
