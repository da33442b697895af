"""The project documents itself: every document a docstring, config or README cites exists, with the section cited."""

from __future__ import annotations

import importlib
import re

import pytest
from conftest import ROOT

SOURCES = sorted([*ROOT.glob("*.md"), *(ROOT / "docs").glob("*.md"), *(ROOT / "conf").rglob("*.yaml"),
                  *(p for d in ("algorithms", "envs", "dectl", "runtime", "experiments", "tests")
                    for p in (ROOT / d).rglob("*.py") if p.name != "test_docs.py")])
MD_PATH = re.compile(r"(?<![\w/.-])((?:[\w.-]+/)*[A-Z][\w.-]*\.md)\b")
"""A cited document: ``README.md``, ``docs/SPEC.md`` (a run's output such as ``report.md`` is lowercase)."""


def cited(pattern: str) -> list[tuple[str, str]]:
    return [(str(path.relative_to(ROOT)), match) for path in SOURCES
            for match in re.findall(pattern, path.read_text())]


PATH = re.compile(r"(?<![\w/.-])((?:algorithms|envs|dectl|runtime|experiments|tests|conf|docs)/[\w/.-]*\w\.(?:py|yaml|png))")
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
    missing = [(src, doc) for src, doc in cited(MD_PATH.pattern) if not (ROOT / doc).is_file()]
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
