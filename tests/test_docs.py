"""The documentation: links stay inside the repository, no references to files users don't have,
and the mkdocs site builds with `--strict`.

Each check is also run on a small, deliberately broken example so that it can be seen to fail.
"""

import importlib.util
import os
import re
import subprocess
import sys
import unicodedata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def doc_files(root: Path = ROOT) -> list[Path]:
    """Every Markdown page of the manual plus the README."""
    return sorted((root / "docs").rglob("*.md")) + [root / "README.md"]


# --------------------------------------------------------------------------------------------
# Markdown parsing (just enough for links and headings)

_FENCE = re.compile(r"^\s*(```|~~~)")
_INLINE_CODE = re.compile(r"`[^`\n]*`")
# [text](target "title") and ![alt](target); the target has no spaces (or is in <...>)
_LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(\s*(<[^>]*>|[^)\s]*)(?:\s+\"[^\"]*\")?\s*\)")
_REF_DEF = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*(\S+)")
_HTML_SRC = re.compile(r"""<(?:img|a)\b[^>]*\b(?:src|href)\s*=\s*["']([^"']+)["']""", re.IGNORECASE)
_HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$")
_ATTR = re.compile(r"\s*\{([^}]*)\}\s*$")


def _prose_lines(text: str) -> list[str]:
    """Lines outside fenced code blocks, with inline code removed."""
    out, fenced = [], False
    for line in text.splitlines():
        if _FENCE.match(line):
            fenced = not fenced
            continue
        if not fenced:
            out.append(_INLINE_CODE.sub("", line))
    return out


def slugify(title: str) -> str:
    """The anchor Python-Markdown's `toc` extension (so mkdocs) gives a heading."""
    value = unicodedata.normalize("NFKD", title).encode("ascii", "ignore").decode("ascii")
    value = re.sub(r"[^\w\s-]", "", value).strip().lower()
    return re.sub(r"[-\s]+", "-", value)


def anchors(path: Path) -> set[str]:
    """The heading anchors of a Markdown file (explicit `{#id}` or the toc slug)."""
    found: set[str] = set()
    fenced = False
    for line in path.read_text(encoding="utf-8").splitlines():
        if _FENCE.match(line):
            fenced = not fenced
            continue
        m = None if fenced else _HEADING.match(line)
        if not m:
            continue
        title = m.group(2)
        attr = _ATTR.search(title)
        if attr:
            ids = re.findall(r"#([\w-]+)", attr.group(1))
            title = title[: attr.start()]
            if ids:
                found.add(ids[0])
                continue
        title = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", title).replace("`", "").replace("*", "")
        slug = slugify(title)
        n, base = 0, slug
        while slug in found:  # duplicates get _1, _2, ... like Python-Markdown
            n += 1
            slug = f"{base}_{n}"
        found.add(slug)
    return found


def link_targets(path: Path) -> list[str]:
    """Link and image targets of a Markdown file (outside code)."""
    targets = []
    for line in _prose_lines(path.read_text(encoding="utf-8")):
        targets += [t.strip("<>") for t in _LINK.findall(line)]
        targets += _REF_DEF.findall(line)
        targets += _HTML_SRC.findall(line)
    return targets


def broken_links(path: Path, root: Path = ROOT) -> list[str]:
    """Problems with the relative links of `path`: one line each, empty when all is well.

    Every relative link or image target must be a file inside `root` (never outside it, never an
    absolute path), and a `#anchor` must name a heading of the target (or of `path` itself).
    Web addresses (`http:`, `https:`, `mailto:`) are not followed.
    """
    root = root.resolve()
    problems = []
    for target in link_targets(path):
        if re.match(r"^[a-zA-Z][a-zA-Z0-9+.-]*:", target):
            if not re.match(r"^(https?|mailto):", target):
                problems.append(f"{target}: not a relative link or a web address")
            continue
        file_part, _, anchor = target.partition("#")
        if file_part.startswith(("/", "\\")):
            problems.append(f"{target}: absolute path (use a path relative to the page)")
            continue
        dest = (path.parent / file_part).resolve() if file_part else path.resolve()
        try:
            dest.relative_to(root)
        except ValueError:
            problems.append(f"{target}: points outside the repository")
            continue
        if not dest.exists():
            problems.append(f"{target}: no such file")
            continue
        if anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            problems.append(f"{target}: no heading with anchor #{anchor} in {dest.name}")
    return problems


# References to files users do not have (the specification lives outside the repository) and to
# issue numbers of the project's tracker.
_FORBIDDEN = re.compile(
    r"MODEL\.md|DESIGN\.md|STYLE\.md|\.\./shared\b|(?i:\bissues?\s*#?\s*\d+)|(?<![\w&/#])#\d+\b"
)


def forbidden_references(text: str) -> list[str]:
    """Every spec-file or issue-number reference in `text` (outside fenced code)."""
    hits = []
    fenced = False
    for line in text.splitlines():
        if _FENCE.match(line):
            fenced = not fenced
            continue
        if not fenced:
            hits += [m.group(0) for m in _FORBIDDEN.finditer(line)]
    return hits


# --------------------------------------------------------------------------------------------
# (a) links


@pytest.mark.parametrize("path", doc_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_links_resolve_inside_the_repository(path):
    assert broken_links(path) == []


def test_link_checker_finds_broken_links(tmp_path):
    (tmp_path / "docs").mkdir()
    (tmp_path / "code.py").write_text("x = 1\n")
    (tmp_path / "docs" / "b.md").write_text("# Bearing loads {#loads}\n\n## Radial `x` load\n")
    page = tmp_path / "docs" / "a.md"
    page.write_text(
        "# Title\n\n"
        "[ok](b.md) [ok anchor](b.md#loads) [ok slug](b.md#radial-x-load) [self](#title)\n"
        "[ok up](../code.py) [web](https://example.org/x) ![img ok](b.md)\n"
        "[missing](nothere.md) [bad anchor](b.md#nope) [outside](../../shared/MODEL.md)\n"
        "[absolute](/etc/passwd) ![img missing](fig.png) [self bad](#nope)\n"
        "```\n[in code](ignored.md)\n```\n`[inline](ignored.md)`\n"
    )
    problems = broken_links(page, root=tmp_path)
    got = sorted(p.split(":")[0] for p in problems)
    assert got == sorted(
        ["nothere.md", "b.md#nope", "../../shared/MODEL.md", "/etc/passwd", "fig.png", "#nope"]
    )
    assert any("outside the repository" in p for p in problems)
    assert any("absolute path" in p for p in problems)


def test_heading_anchors_follow_mkdocs():
    assert slugify("Flank normal and projection vector") == "flank-normal-and-projection-vector"
    assert slugify("Guyan (static) condensation") == "guyan-static-condensation"
    assert slugify("Craig–Bampton condensation") == "craigbampton-condensation"


# --------------------------------------------------------------------------------------------
# (b) no references to the specification files or to issue numbers


@pytest.mark.parametrize("path", doc_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_no_spec_or_issue_references(path):
    assert forbidden_references(path.read_text(encoding="utf-8")) == []


def test_reference_check_finds_spec_and_issue_references():
    text = (
        "See MODEL.md §3.2 and DESIGN.md, the style in STYLE.md, [x](../shared/README.md).\n"
        "Fixed in issue 17, issue #8 and #12.\n"
        "Fine: [gear mesh](gear-mesh.md#mesh-force), api/model.md, C# code, bearing 1, a-#b.\n"
        "Issue 3 counts too.\n"
        "```\nMODEL.md inside a code block is an example, not a reference\n```\n"
    )
    assert forbidden_references(text) == [
        "MODEL.md", "DESIGN.md", "STYLE.md", "../shared", "issue 17", "issue #8", "#12", "Issue 3"
    ]


# --------------------------------------------------------------------------------------------
# (c) the site builds with --strict

_HAVE_MKDOCS = all(
    importlib.util.find_spec(m) is not None for m in ("mkdocs", "material", "mkdocstrings")
)
_NO_MKDOCS = "mkdocs is not installed: install the docs extra, pip install -e '.[docs]'"


def _mkdocs_build(config: Path, site: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    return subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(config),
         "-d", str(site)],
        capture_output=True, text=True, timeout=300, env=env, cwd=config.parent, check=False,
    )


@pytest.mark.skipif(not _HAVE_MKDOCS, reason=_NO_MKDOCS)
def test_site_builds_strict(tmp_path):
    site = tmp_path / "site"
    proc = _mkdocs_build(ROOT / "mkdocs.yml", site)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    # the API pages (rendered from the docstrings) must not cite files users don't have either
    hits = {}
    for html in sorted(site.rglob("*.html")):
        text = re.sub(r"<[^>]+>", " ", html.read_text(encoding="utf-8"))
        found = forbidden_references(text)
        if found:
            hits[str(html.relative_to(site))] = sorted(set(found))
    assert hits == {}


@pytest.mark.skipif(not _HAVE_MKDOCS, reason=_NO_MKDOCS)
def test_strict_build_fails_on_a_broken_link(tmp_path):
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "index.md").write_text("# Home\n\n[gone](missing.md)\n")
    config = tmp_path / "mkdocs.yml"
    config.write_text("site_name: t\ndocs_dir: docs\n")
    proc = _mkdocs_build(config, tmp_path / "site")
    assert proc.returncode != 0
    assert "missing.md" in proc.stdout + proc.stderr
