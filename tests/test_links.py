"""Every relative link and image in the user documents (README.md, docs/, benchmarks/README.md, the committed
results/*/RESULTS.md, the lab notebook) resolves to a file, and every anchor to a heading; the README stays a short
user's document whose moved sections are all linked."""
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted(ROOT.glob("docs/*.md")), ROOT / "benchmarks" / "README.md",
        *sorted(ROOT.glob("results/*/RESULTS.md")), ROOT / "experiments" / "EXPERIMENTS.md",
        ROOT / "experiments" / "README.md", ROOT / "experiments" / "diag_trajectory_variance.md"]
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")


def _anchors(text: str) -> set[str]:
    """GitHub's heading slugs: lower case, punctuation dropped, spaces to hyphens."""
    out = set()
    for heading in re.findall(r"^#+\s+(.*)$", text, flags=re.M):
        slug = re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")
        out.add(slug)
    return out


def broken_links(doc: Path) -> list[str]:
    """The relative links, images and in-page anchors of ``doc`` that resolve to nothing."""
    text = doc.read_text(encoding="utf-8")
    text_no_code = re.sub(r"```.*?```", "", text, flags=re.S)
    broken = []
    for target in LINK.findall(text_no_code):
        if re.match(r"^[a-z]+://", target) or target.startswith("mailto:"):
            continue
        path, _, anchor = target.partition("#")
        if not path:
            if anchor not in _anchors(text):
                broken.append(target)
            continue
        if not (doc.parent / path).exists():
            broken.append(target)
        elif anchor and path.endswith(".md") and anchor not in _anchors((doc.parent / path).read_text(encoding="utf-8")):
            broken.append(target)
    return broken


@pytest.mark.parametrize("doc", DOCS, ids=[str(d.relative_to(ROOT)) for d in DOCS])
def test_relative_links_resolve(doc):
    assert not broken_links(doc), f"{doc.relative_to(ROOT)}: broken links {broken_links(doc)}"


def test_the_checker_catches_broken_links(tmp_path):
    (tmp_path / "figures").mkdir()
    (tmp_path / "figures" / "fig.png").write_bytes(b"png")
    doc = tmp_path / "RESULTS.md"
    doc.write_text("# Results\n\n## Figures\n\n![ok](figures/fig.png) ![old generator](figures/fig.png.png) "
                   "[up](#results) [nowhere](#no-such-heading) [missing](docs/nothing.md) [web](https://x.org/a)\n"
                   "```\n[in code](not/checked.md)\n```\n")
    assert broken_links(doc) == ["figures/fig.png.png", "#no-such-heading", "docs/nothing.md"]


def test_committed_results_hold_no_machine_paths():
    """Every file under results/ names folders relative to the repository (or the results folder), never a
    machine's absolute path."""
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "results"
    absolute = re.compile(r"(?<![\w.])(/(work|home|root|tmp|Users|mnt|scratch|data)/|[A-Z]:\\\\)")
    offenders = [str(p.relative_to(root)) for p in root.rglob("*")
                 if p.is_file() and p.suffix in (".md", ".json", ".csv", ".txt", ".yaml")
                 and absolute.search(p.read_text(errors="ignore"))]
    assert not offenders, f"absolute paths in {offenders[:5]}"


def test_readme_is_a_short_users_document():
    """At most 350 lines, no session or issue numbers or commit hashes, and every document that holds what moved
    out of it is linked from it."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 350
    assert not re.search(r"\b(session|issue)s? \d+|\bcommit [0-9a-f]{7,}", text, flags=re.I)
    linked = {target.partition("#")[0] for target in LINK.findall(text)}
    for moved in ("docs/envs.md", "docs/reliability.md", "docs/configuration.md", "docs/results.md",
                  "docs/deviations.md", "docs/architecture.md", "benchmarks/README.md", "experiments/EXPERIMENTS.md",
                  "results/suite/RESULTS.md", "results/paper/RESULTS.md", "experiments/README.md"):
        assert moved in linked, f"README.md does not link {moved}"
    every_doc = {p.relative_to(ROOT).as_posix() for p in ROOT.glob("docs/*.md")}
    assert every_doc <= linked, f"docs not linked from the README: {sorted(every_doc - linked)}"
