"""The project documents itself: every document a docstring, config or doc cites exists, with the section cited;
every link and figure of the docs resolves, every figure is shown somewhere, and README stays a README."""

from __future__ import annotations

import importlib
import re

import pytest
from conftest import ROOT

DOCS = sorted([*ROOT.glob("*.md"), *(ROOT / "docs").rglob("*.md")])
SOURCES = sorted([*DOCS, *(ROOT / "conf").rglob("*.yaml"),
                  *(p for d in ("algorithms", "envs", "dectl", "runtime", "experiments", "tests")
                    for p in (ROOT / d).rglob("*.py") if p.name != "test_docs.py")])
MD_PATH = re.compile(r"(?<![\w/.-])((?:[\w.-]+/)*[A-Z][\w.-]*\.md)\b")
"""A cited document: ``README.md``, ``docs/SPEC.md``, ``../../README.md`` from a page in ``docs/`` (a run's output
such as ``report.md`` is lowercase)."""
README_LINES = 300
"""README is the front page: what DecTL is, how to run it, and links; the details live in ``docs/``."""


def cited(pattern: str) -> list[tuple[str, str]]:
    return [(str(path.relative_to(ROOT)), match) for path in SOURCES
            for match in re.findall(pattern, path.read_text())]


PATH = re.compile(r"(?<![\w/.-])((?:algorithms|envs|dectl|runtime|experiments|tests|conf|docs)/[\w/.-]*\w\.(?:py|yaml|png|md))")
DOTTED = re.compile(r"(?<![\w/.])((?:algorithms|envs|dectl|runtime)(?:\.[A-Za-z_]\w*)+)")


def test_every_cited_file_exists():
    missing = [(src, path) for src, path in cited(PATH.pattern) if not (ROOT / path).exists()]
    assert missing == []


def resolves(dotted: str) -> bool:
    """Whether ``a.b.c`` names a module of the project, or an attribute of one."""
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for name in parts[cut:]:
            if not hasattr(obj, name):
                return False
            obj = getattr(obj, name)
        return True
    return False


def test_every_cited_module_and_name_exists():
    names = {name.rstrip(".") for _, name in cited(DOTTED.pattern)}
    assert names and [n for n in sorted(names) if not resolves(n)] == []


def test_every_cited_document_exists():
    """From the project root, or from the citing file for a relative path (``../guides/runs.md``)."""
    missing = [(src, doc) for src, doc in cited(MD_PATH.pattern)
               if not ((ROOT / src).parent / doc if doc.startswith(".") else ROOT / doc).is_file()]
    assert missing == []


@pytest.mark.parametrize("doc", ["docs/SPEC.md", "docs/ARCHITECTURE.md"])
def test_the_design_documents_exist_and_speak_of_this_project(doc):
    text = (ROOT / doc).read_text()
    assert text.startswith("# DecTL") and len(text) > 2000


def test_every_cited_spec_section_exists():
    spec = (ROOT / "docs" / "SPEC.md").read_text()
    sections = {n for src, ref in cited(r"docs/SPEC\.md (§[\d.]+(?:[–-][\d.]+)?(?:, §[\d.]+)*)")
                for n in re.findall(r"\d+(?:\.\d+)?", ref)}
    missing = [n for n in sorted(sections) if not re.search(rf"^#+ {re.escape(n)}[. ]", spec, re.M)]
    assert sections and missing == []


def test_every_cited_architecture_section_exists():
    text = (ROOT / "docs" / "ARCHITECTURE.md").read_text()
    missing = [(src, name) for src, name in cited(r'docs/ARCHITECTURE\.md "([^"]+)"') if name not in text]
    assert missing == []


def test_every_cited_readme_section_exists():
    headings = re.findall(r"^#+ (.+)$", (ROOT / "README.md").read_text(), re.M)
    missing = [(src, name) for src, name in cited(r'README(?:\.md)?(?:\'s)? "([^"]+)"')
               if not any(name in heading for heading in headings)]
    assert missing == []


def test_readme_stays_within_its_line_budget():
    lines = len((ROOT / "README.md").read_text().splitlines())
    assert lines <= README_LINES, f"README.md has {lines} lines; move the details to docs/"


LINK = re.compile(r"\]\(([^)\s]+)\)")
"""A Markdown link or image target: ``[text](target)``, ``![alt](target)``."""


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def anchors(doc) -> set[str]:
    return {slug(h) for h in re.findall(r"^#+ (.+)$", doc.read_text(), re.M)}


@pytest.mark.parametrize("group", ["algo", "env", "experiment"])
def test_the_readme_names_every_option_of_the_main_config_groups(group):
    readme = (ROOT / "README.md").read_text()
    missing = [p.stem for p in sorted((ROOT / "conf" / group).glob("*.yaml")) if f"`{p.stem}`" not in readme]
    assert missing == [], f"conf/{group} options the README does not name"


def test_every_link_of_the_docs_resolves_to_a_file_and_heading():
    broken = []
    for doc in DOCS:
        for target in LINK.findall(doc.read_text()):
            if re.match(r"[a-z]+:", target):  # https:, mailto:
                continue
            path, _, anchor = target.partition("#")
            file = (doc.parent / path).resolve() if path else doc
            if not file.exists() or (anchor and file.suffix == ".md" and anchor not in anchors(file)):
                broken.append((str(doc.relative_to(ROOT)), target))
    assert broken == []


def test_the_slug_of_a_heading_is_githubs_anchor():
    assert slug("C2 and C3 on the torus 5×5, seed-batched (20,000 frames)") == "c2-and-c3-on-the-torus-55-seed-batched-20000-frames"
    assert slug("A quadrotor team (`env=quadrotor`)") == "a-quadrotor-team-envquadrotor"


FIGURE = re.compile(r"(?<![\w.-])((?:[\w.-]+/)*figures/[\w.-]+\.png)")
"""A figure a doc shows or names: ``docs/figures/x.png`` from the root, ``../figures/x.png`` from a page."""


def figures_cited() -> dict:
    """Every figure named in a doc, resolved (from the citing doc when the path is relative), with its citer."""
    out = {}
    for doc in DOCS:
        for ref in FIGURE.findall(doc.read_text()):
            path = (ROOT / ref) if ref.startswith("docs/") else (doc.parent / ref)
            out.setdefault(path.resolve(), str(doc.relative_to(ROOT)))
    return out


def test_every_figure_a_doc_cites_exists():
    cited_figures = figures_cited()
    assert cited_figures and [(src, str(f)) for f, src in cited_figures.items() if not f.is_file()] == []


def test_every_figure_is_cited_by_some_doc():
    shown = set(figures_cited())
    unused = [f.name for f in sorted((ROOT / "docs" / "figures").glob("*.png")) if f.resolve() not in shown]
    assert unused == []
