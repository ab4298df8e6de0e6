"""The README and the docs pages.

The README's quick start is the truth CI runs: its test command is .ci/run's, verbatim. The
README stays a front page (at most 200 lines), and every relative link of the README and of
docs/*.md points at a file that exists, and at a heading of it when the link has an anchor.
"""

import re
from pathlib import Path
from urllib.parse import unquote

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
MAX_README_LINES = 200

FENCE = re.compile(r"^ *(```|~~~).*?^ *\1 *$", re.S | re.M)
INLINE_CODE = re.compile(r"`[^`\n]*`")
# [text](target) and ![alt](target), with an optional "title"; reference definitions [x]: target.
INLINE_LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\[\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
REFERENCE_LINK = re.compile(r"^ {0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s|$)", re.M)
HTML_LINK = re.compile(r"""<(?:a|img)\b[^>]*?\b(?:href|src)\s*=\s*["']([^"']+)["']""", re.I)
EXTERNAL = re.compile(r"^(?:[a-z][a-z0-9+.-]*:|//)", re.I)  # http:, https:, mailto:, ...


def quick_start_commands() -> list[str]:
    text = README.read_text()
    section = re.search(r"^## Quick start\n(.*?)^## ", text, re.S | re.M)
    assert section, "README.md has no '## Quick start' section"
    blocks = re.findall(r"```(?:bash|sh)\n(.*?)```", section.group(1), re.S)
    return [line.strip() for block in blocks for line in block.splitlines() if line.strip()]


def test_quick_start_has_exactly_two_commands():
    assert len(quick_start_commands()) == 2


def test_ci_runs_the_readme_test_command_verbatim():
    test_command = quick_start_commands()[1]
    assert "pytest" in test_command
    ci_lines = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert test_command in ci_lines


def test_the_readme_is_a_front_page():
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) <= MAX_README_LINES, (
        f"README.md has {len(lines)} lines (at most {MAX_README_LINES}): move reference material to docs/")


# -- links -----------------------------------------------------------------------------------

def markdown_pages() -> list[Path]:
    return [README] + sorted((ROOT / "docs").glob("*.md"))


def prose(text: str) -> str:
    """The text without code blocks and inline code, where brackets are not links."""
    return INLINE_CODE.sub("", FENCE.sub("", text))


def links(text: str) -> list[str]:
    body = prose(text)
    return INLINE_LINK.findall(body) + REFERENCE_LINK.findall(body) + HTML_LINK.findall(body)


def heading_anchors(text: str) -> set[str]:
    """GitHub's anchors of a page's headings: lower case, punctuation dropped, spaces to
    hyphens, and -1, -2, ... appended to repeated ones."""
    anchors: set[str] = set()
    seen: dict[str, int] = {}
    for line in FENCE.sub("", text).splitlines():
        match = re.match(r"^ {0,3}#{1,6}\s+(.*?)\s*#*\s*$", line)
        if not match:
            continue
        title = re.sub(r"`|\*\*|__|\[([^\]]*)\]\([^)]*\)", r"\1", match.group(1)).strip().lower()
        slug = re.sub(r"[^\w\- ]", "", title).replace(" ", "-")
        count = seen.get(slug, 0)
        seen[slug] = count + 1
        anchors.add(slug if count == 0 else f"{slug}-{count}")
    return anchors


def broken_links(page: Path) -> list[str]:
    text = page.read_text(encoding="utf-8")
    problems = []
    for target in links(text):
        if EXTERNAL.match(target):
            continue
        path_part, _, anchor = target.partition("#")
        destination = (page.parent / unquote(path_part)).resolve() if path_part else page
        where = f"{page.relative_to(ROOT)}: ({target})"
        if not destination.exists():
            problems.append(f"{where}: no such file {destination}")
            continue
        if anchor and destination.suffix == ".md":
            if unquote(anchor).lower() not in heading_anchors(destination.read_text(encoding="utf-8")):
                problems.append(f"{where}: no heading with anchor #{anchor} in {destination.relative_to(ROOT)}")
    return problems


def test_the_link_checker_sees_links_and_anchors():
    text = "# A title\n## The paper's Figs. 5 and 6\n[x](a.md#b) ![y](fig.png) `[z](not-a-link)`\n" \
           "```\n[w](inside-code.md)\n```\n[r]: ref.md\n"
    assert links(text) == ["a.md#b", "fig.png", "ref.md"]
    assert heading_anchors(text) == {"a-title", "the-papers-figs-5-and-6"}
    assert heading_anchors("## MAVLink / HIL\n## Same\n## Same\n") == {"mavlink--hil", "same", "same-1"}


def test_every_relative_link_of_the_readme_and_the_docs_resolves():
    pages = markdown_pages()
    assert (ROOT / "docs" / "README.md") in pages
    problems = [problem for page in pages for problem in broken_links(page)]
    assert not problems, "broken links:\n" + "\n".join(problems)


def test_the_readme_links_to_the_docs_and_shows_a_picture():
    targets = links(README.read_text(encoding="utf-8"))
    assert any(t.endswith(".png") for t in targets), "the README shows no picture"
    linked_pages = {t.partition("#")[0] for t in targets if t.startswith("docs/") and ".md" in t}
    for page in sorted((ROOT / "docs").glob("*.md")):
        if page.name != "README.md":
            assert f"docs/{page.name}" in linked_pages, f"README.md does not link to docs/{page.name}"
