"""Every "<file>.md n" a config, docstring or doc cites is a file of the repository with a point n.

The configs once cited "PAPER-NOTES n", a file outside the project: a reader of the repository
could not resolve it.
"""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CITATION = re.compile(r"([\w./-]+\.md) (\d+)\b")
OUTSIDE_NOTES = "PAPER" + "-NOTES"  # spelled apart so this file does not cite it


def _sources():
    for pattern in ("configs/**/*.toml", "companion/**/*.py", "sitl_mock/**/*.py",
                    "benchmarks/**/*.py", "docs/**/*.md", "README.md"):
        yield from ROOT.glob(pattern)


def _points(md: Path) -> set[int]:
    return {int(m.group(1)) for m in re.finditer(r"^\s*(\d+)\. ", md.read_text(), re.M)}


def test_no_citation_of_the_notes_outside_the_project():
    found = [f"{p.relative_to(ROOT)}:{i}" for p in _sources()
             for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
             if OUTSIDE_NOTES in line]
    assert not found, found


def test_every_numbered_citation_resolves_to_a_point_of_a_repository_file():
    cites = [(p, m.group(1), int(m.group(2))) for p in _sources()
             for m in CITATION.finditer(p.read_text(encoding="utf-8"))]
    assert any(f == "docs/interpretations.md" for _, f, _ in cites)  # the configs cite it
    bad = [f"{p.relative_to(ROOT)}: {f} {n}" for p, f, n in cites
           if not (ROOT / f).is_file() or n not in _points(ROOT / f)]
    assert not bad, bad
