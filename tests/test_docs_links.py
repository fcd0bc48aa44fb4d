"""Every relative link of README.md and docs/*.md leads somewhere, and the README stays short.

A link is ``[text](target)``, ``![alt](target)`` or a reference definition ``[label]: target``,
outside code blocks and code spans. A target with a scheme (``https:``, ``mailto:``) is not checked.
Any other target must name an existing file or folder, relative to the page it is in; a
``#anchor`` on a Markdown page (or alone, for the page itself) must be one of that page's heading
anchors, made by GitHub's rules: the heading's text as rendered, lower-cased, without punctuation
or symbols (letters, marks, digits, ``_``, ``-`` and spaces stay), each space a ``-``, and ``-1``,
``-2``, … after the second and later headings with the same anchor.
"""

from __future__ import annotations

import re
import unicodedata
from pathlib import Path
from urllib.parse import unquote

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
PAGES = [README, *sorted((ROOT / "docs").glob("*.md"))]
README_MAX_LINES = 260

#: links known to be broken in pages this file's owner does not edit: (page, target) -> reason.
#: Such a page's test is marked xfail while the link is broken, and passes once it resolves.
KNOWN_BROKEN: dict[tuple[str, str], str] = {}

FENCE = re.compile(r"^\s*(```|~~~)")
CODE_SPAN = re.compile(r"(`+)(.+?)\1")
INLINE_LINK = re.compile(r"!?\[((?:[^\[\]]|\[[^\]]*\])*)\]\(\s*<?([^)\s>]*)>?(?:\s+(?:\"[^\"]*\"|'[^']*'))?\s*\)")
REFERENCE = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s+.*)?$")
HEADING = re.compile(r"^\s{0,3}(#{1,6})\s+(.*?)(?:\s+#+)?\s*$")
HTML_ID = re.compile(r"""<a\s+(?:name|id)=["']([^"']+)["']""")
SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")


def prose_lines(text: str) -> list[str]:
    """The page's lines outside fenced code blocks (code blocks' lines become empty)."""
    out, fenced = [], False
    for line in text.splitlines():
        if FENCE.match(line):
            fenced = not fenced
            out.append("")
        else:
            out.append("" if fenced else line)
    return out


def rendered(heading: str) -> str:
    """A heading's text as GitHub renders it: code spans verbatim, links as their text, no markup."""
    spans: list[str] = []

    def keep(m: re.Match[str]) -> str:
        spans.append(m.group(2).strip())
        return f"\0{len(spans) - 1}\0"

    text = CODE_SPAN.sub(keep, heading)
    text = INLINE_LINK.sub(lambda m: m.group(1), text)
    text = re.sub(r"<[^>]+>", "", text)
    text = text.replace("*", "")
    text = re.sub(r"(?<!\w)_+|_+(?!\w)", "", text)
    return re.sub(r"\0(\d+)\0", lambda m: spans[int(m.group(1))], text)


def slug(heading: str) -> str:
    """GitHub's anchor for one heading (before the suffix that tells repeated anchors apart)."""
    kept = "".join(c for c in rendered(heading).lower()
                   if c in " -" or unicodedata.category(c)[0] in "LMN" or unicodedata.category(c) == "Pc")
    return kept.replace(" ", "-")


def anchors(text: str) -> set[str]:
    """Every anchor of a page: its headings' (repeats numbered as GitHub numbers them) and HTML ids."""
    seen: dict[str, int] = {}
    found: set[str] = set()
    for line in prose_lines(text):
        found.update(HTML_ID.findall(line))
        m = HEADING.match(line)
        if not m:
            continue
        base = slug(m.group(2))
        n = seen.get(base, 0)
        seen[base] = n + 1
        found.add(base if n == 0 else f"{base}-{n}")
    return found


def links(text: str) -> list[tuple[int, str]]:
    """(line number, target) of every link of a page, outside code."""
    out = []
    for number, line in enumerate(prose_lines(text), 1):
        line = CODE_SPAN.sub("code", line)
        out.extend((number, m.group(2)) for m in INLINE_LINK.finditer(line))
        if m := REFERENCE.match(line):
            out.append((number, m.group(1)))
    return out


def broken_links(page: Path, text: str | None = None) -> list[str]:
    """What is wrong with each relative link of ``page`` (its text read from disk unless given)."""
    text = page.read_text(encoding="utf-8") if text is None else text
    wrong = []
    for number, target in links(text):
        if not target or SCHEME.match(target):
            continue
        path_part, _, anchor = target.partition("#")
        dest = page if not path_part else (page.parent / unquote(path_part)).resolve()
        if dest != page and not dest.exists():
            wrong.append(f"{page.name}:{number}: {target}: no such file {dest}")
            continue
        if anchor and dest.suffix == ".md" and (dest == page or dest.is_file()):
            dest_text = text if dest == page else dest.read_text(encoding="utf-8")
            if unquote(anchor) not in anchors(dest_text):
                wrong.append(f"{page.name}:{number}: {target}: no heading with the anchor #{anchor} in {dest.name}")
    return wrong


@pytest.mark.parametrize("page", PAGES, ids=[str(p.relative_to(ROOT)) for p in PAGES])
def test_every_relative_link_resolves(page: Path) -> None:
    rel = str(page.relative_to(ROOT))
    wrong = broken_links(page)
    known = [reason for (where, target), reason in KNOWN_BROKEN.items()
             if where == rel and any(f": {target}:" in w for w in wrong)]
    unknown = [w for w in wrong if not any(f": {t}:" in w for (where, t) in KNOWN_BROKEN if where == rel)]
    assert unknown == []
    if known:
        pytest.xfail("; ".join(known))


def test_the_readme_is_at_most_260_lines() -> None:
    assert len(README.read_text(encoding="utf-8").splitlines()) <= README_MAX_LINES


def test_the_readme_maps_every_document() -> None:
    text = README.read_text(encoding="utf-8")
    unmapped = [p.name for p in PAGES[1:] if f"](docs/{p.name})" not in text]
    assert unmapped == []


def test_slugs_follow_githubs_rules() -> None:
    assert slug("Operator's quick start") == "operators-quick-start"
    assert slug("The GCS's mission view after a replan") == "the-gcss-mission-view-after-a-replan"
    assert slug("`lavlink status --watch`") == "lavlink-status---watch"
    assert slug("Threats on the GCS map: `fence.mirror`") == "threats-on-the-gcs-map-fencemirror"
    assert slug("Table 2: paper-table1, n = 10, 15, 20 (20 seeds; load 1.5–1.6)") == \
        "table-2-paper-table1-n--10-15-20-20-seeds-load-1516"
    assert slug("D8. Compiled kernels (numba, `cache=True`)") == "d8-compiled-kernels-numba-cachetrue"
    assert slug("The [upload](x.md) **cycle**") == "the-upload-cycle"
    assert slug("`mission_id` and _emphasis_") == "mission_id-and-emphasis"
    assert anchors("# A\n## A\n```\n## B\n```\n## A\n") == {"a", "a-1", "a-2"}


def test_the_checker_finds_a_broken_link_and_a_broken_anchor(tmp_path: Path) -> None:
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "there.md").write_text("# There\n\n## The upload cycle\n")
    page = tmp_path / "README.md"
    good = ("[ok](docs/there.md) [ok](docs/there.md#the-upload-cycle) [ok](#here) [web](https://example.org/x)\n"
            "# Here\n`[not a link](nowhere.md)`\n```\n[not a link](nowhere.md)\n```\n[ref]: docs/there.md\n")
    assert broken_links(page, good) == []
    bad = "# Here\n[gone](docs/gone.md)\n[anchor](docs/there.md#the-upload)\n![fig](docs/f.png)\n[x](#nowhere)\n[r]: gone.md\n"
    wrong = broken_links(page, bad)
    assert [w.split(": ")[1] for w in wrong] == ["docs/gone.md", "docs/there.md#the-upload", "docs/f.png",
                                                 "#nowhere", "gone.md"]
    assert "no heading with the anchor #the-upload in there.md" in wrong[1]
