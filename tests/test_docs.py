"""The documentation site builds, the README stays short, links resolve, tables carry their provenance,
every file under docs/ is on a page, and docs/ stays small."""

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
RESULTS = DOCS / "results"

_FENCE = re.compile(r"^(\s*)(```|~~~).*?^\1\2", re.M | re.S)
_INLINE_CODE = re.compile(r"`[^`\n]*`")
_LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
_SNIPPET = re.compile(r"^\s*--8<--\s+\"([^\"]+)\"", re.M)


def _prose(text: str) -> str:
    """Markdown without fenced code blocks and inline code (links there are not links)."""
    return _INLINE_CODE.sub("", _FENCE.sub("", text))


def _relative_links(path: Path) -> list[str]:
    out = []
    for target in _LINK.findall(_prose(path.read_text())):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            continue  # http:, https:, mailto:, in-page anchors
        out.append(target.split("#", 1)[0])
    return out


def _doc_pages() -> list[Path]:
    return sorted(p for p in DOCS.rglob("*.md") if not p.is_relative_to(RESULTS))


def test_mkdocs_build_strict(tmp_path):
    """`mkdocs build --strict`: broken links, pages missing from the nav, missing includes and docstring
    warnings fail it. Needs the `docs` extra (`all` includes it)."""
    try:
        import mkdocs  # noqa: F401
    except ImportError:
        pytest.fail('mkdocs is not installed: pip install -e ".[docs]"')
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
                          cwd=ROOT, capture_output=True, text=True, env=env, timeout=600)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, f"mkdocs build --strict failed:\n{log[-6000:]}"
    index = (tmp_path / "site" / "index.html").read_text()
    assert "cloth-env" in index
    # The includes were expanded: a generated table's provenance header is in the built page.
    perf = (tmp_path / "site" / "performance" / "index.html").read_text()
    assert "python -m cloth_env.bench.kernel" in perf and "--8&lt;--" not in perf and "--8<--" not in perf
    # ... folded into a "Provenance" block (docs/hooks/provenance.py), so the table reads first.
    folded = perf.count('<details class="info">\n<summary>Provenance</summary>\n<p><strong>Command:</strong>')
    assert folded >= 5 and folded == perf.count("<p><strong>Command:</strong>"), "a provenance header is not folded"
    # The set-up commands and the "Where things are" table are written once, in the README, and
    # included on the getting-started page (snippet sections), not copied.
    start = (tmp_path / "site" / "getting-started" / "index.html").read_text()
    readme = (ROOT / "README.md").read_text()
    for section in ("setup", "train", "where"):
        assert f"--8<-- [start:{section}]" in readme and f"--8<-- [end:{section}]" in readme, section
    assert "Main job</strong>" in start and "Install <code>torch==2.13.0</code> first" in start
    assert "you are looking for" in start and "cloth_env/_versions.py" in start
    assert "--8&lt;--" not in start and "[start:" not in start


def test_readme_is_short():
    n = len((ROOT / "README.md").read_text().splitlines())
    assert n <= 250, f"README.md has {n} lines; the limit is 250 (put the detail in docs/)"


@pytest.mark.parametrize("path", [ROOT / "README.md", *_doc_pages()], ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(path):
    missing = [t for t in _relative_links(path) if t and not (path.parent / t).exists()]
    assert not missing, f"{path.relative_to(ROOT)}: links to missing files {missing}"
    includes = _SNIPPET.findall(path.read_text())
    gone = [s for s in includes if not (ROOT / s.split(":", 1)[0]).is_file()]
    assert not gone, f"{path.relative_to(ROOT)}: includes missing files {gone}"


def test_readme_headline_figures_come_from_their_files():
    """Each bold figure of the README's headline results is in an output file its bullet links to."""
    text = (ROOT / "README.md").read_text()
    section = text.split("## Headline results", 1)[1].split("\n## ", 1)[0]
    n = len(section.strip("\n").splitlines()) + 1  # with its heading
    assert n <= 15, f"the README's headline is {n} lines; the limit is 15 (one result per line)"
    bullets = re.split(r"\n(?=- )", section.strip())
    checked = 0
    for bullet in (b for b in bullets if b.startswith("- ")):
        assert "\n" not in bullet.strip(), f"one result per line: {bullet[:80]}"
        files = [ROOT / t for t in _relative_links_in(bullet)
                 if "results/" in t or t.endswith(("accuracy.md", "stability.md"))]
        assert files, f"headline bullet without a linked output file: {bullet[:80]}"
        sources = "".join(f.read_text() for f in files)
        for fig in (f for f in re.findall(r"\*\*(.+?)\*\*", bullet, re.S) if re.search(r"\d", f)):
            assert fig in sources, f"README headline figure {fig!r} is not in {[str(f.relative_to(ROOT)) for f in files]}"
            checked += 1
    assert checked >= 5


def _relative_links_in(markdown: str) -> list[str]:
    return [t.split("#", 1)[0] for t in _LINK.findall(_INLINE_CODE.sub("", markdown))
            if not re.match(r"^[a-z][a-z0-9+.-]*:", t)]


def test_every_output_file_states_its_command():
    """Generated tables start with their command, date and machine; stored records with their source."""
    files = sorted(RESULTS.rglob("*.md"))
    assert len(files) >= 10
    for f in files:
        first = f.read_text().splitlines()[0]
        if f.parent.name == "stored":
            assert first.startswith("**Stored record:** `git show"), f
        else:
            assert first.startswith("**Command:** `"), f
            assert "UTC" in f.read_text() and "**Machine:**" in f.read_text(), f
    for name in ("accuracy.md", "stability.md"):  # script outputs in docs/ itself
        assert "python -m cloth_env.bench." in (DOCS / name).read_text().split("\n\n", 1)[0]


def test_rendered_evaluation_tables_match_their_json():
    """The PPO tables in the docs are the current rendering of the stored evaluation JSON."""
    from agents.evaluate import table_from_json

    for name in ("ppo_results", "ppo_px_results", "ppo_v1n_results", "ppo_nf_results"):
        table, _ = table_from_json(DOCS / f"{name}.json")
        assert table in (RESULTS / f"{name}.md").read_text(), name
    table, _ = table_from_json(DOCS / "rllib" / "eval.json")
    assert table in (RESULTS / "rllib_eval.md").read_text()


# The per-episode evaluation files of the v1 recipes left docs/ (docs/results/regenerate.sh restores
# them from this revision): the benchmark's tables are checked against them there.
STORED_REV = "bb66434"


def _stored(name: str, tmp_path: Path) -> Path:
    proc = subprocess.run(["git", "show", f"{STORED_REV}:docs/{name}"], cwd=ROOT, capture_output=True)
    if proc.returncode != 0:
        pytest.skip(f"needs the git history ({STORED_REV}:docs/{name})")
    out = tmp_path / name
    out.write_bytes(proc.stdout)
    return out


def test_benchmark_tables_match_their_stored_json(tmp_path):
    """The recipe's held-out tables and the leaderboard's source table (every recipe, paired with the
    plan) are what their stored evaluation files give."""
    from agents.evaluate import table_from_json

    for name in ("ppo_v1_resdz_heldout", "ppo_v1_resdz_own"):
        table, _ = table_from_json(_stored(f"{name}.json", tmp_path))
        assert table in (RESULTS / f"{name}.md").read_text(), name
    command = (RESULTS / "heldout_summary.md").read_text().split("`", 2)[1]
    args = []
    for arg in shlex.split(command)[2:]:  # "label=path/to/<name>.json", from wherever the run read it
        label, path = arg.rsplit("=", 1)
        args.append(f"{label}={_stored(Path(path).name, tmp_path)}")
    proc = subprocess.run([sys.executable, str(DOCS / "examples" / "heldout_summary.py"), *args],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = [l for l in proc.stdout.splitlines() if l.startswith("|")]
    assert len(rows) >= 10 and "\n".join(rows) in (RESULTS / "heldout_summary.md").read_text()


# Every file under docs/ is shown or named by the site: mkdocs.yml's nav and hooks, and from there
# every page, notebook and included file that mentions it (a relative link or image, a `--8<--`
# include, or its path in the text). A file nothing reaches is a leftover: delete it (git keeps it)
# or put it on a page. Run outputs that no page shows (curves, --json dumps) belong in runs/.
_PATHLIKE = re.compile(r"[\w.-]+(?:/[\w.-]+)*\.\w+")
_FOLLOWED = (".md", ".ipynb", ".yml")
DOCS_LIMIT = 3 * 2**20


def _docs_files() -> list[Path]:
    """The files of docs/ that git would keep (tracked or new, not ignored), else all but caches."""
    proc = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard", "docs"],
                          cwd=ROOT, capture_output=True)
    if proc.returncode == 0:
        files = {ROOT / f for f in proc.stdout.decode().split("\0") if f}
    else:
        files = set(DOCS.rglob("*"))
    return sorted(f for f in files if f.is_file() and "__pycache__" not in f.parts)


def _mkdocs_roots() -> list[Path]:
    import yaml

    config = yaml.safe_load((ROOT / "mkdocs.yml").read_text())

    def leaves(node):
        if isinstance(node, str):
            yield node
        elif isinstance(node, dict):
            for v in node.values():
                yield from leaves(v)
        elif isinstance(node, list):
            for v in node:
                yield from leaves(v)

    docs_dir = ROOT / config.get("docs_dir", "docs")
    return [docs_dir / p for p in leaves(config["nav"])] + [ROOT / h for h in config.get("hooks", [])]


def _unreferenced() -> list[Path]:
    files = {os.path.normpath(f): f for f in _docs_files()}
    reached, todo = set(), []
    for root in _mkdocs_roots():
        key = os.path.normpath(root)
        if key in files and key not in reached:
            reached.add(key)
            todo.append(files[key])
    while todo:
        src = todo.pop()
        for token in _PATHLIKE.findall(src.read_text(errors="replace")):
            for base in (src.parent, ROOT):
                key = os.path.normpath(base / token)
                if key in files and key not in reached:
                    reached.add(key)
                    if files[key].suffix in _FOLLOWED:
                        todo.append(files[key])
    return [f for k, f in sorted(files.items()) if k not in reached]


def test_every_docs_file_is_shown_or_named():
    orphans = [str(f.relative_to(ROOT)) for f in _unreferenced()]
    assert not orphans, ("files under docs/ that no page, included file or mkdocs.yml shows or names "
                         f"(delete them, git keeps them, or put them on a page): {orphans}")


def test_docs_size():
    files = _docs_files()
    total = sum(f.stat().st_size for f in files)
    biggest = sorted(files, key=lambda f: -f.stat().st_size)[:5]
    assert total <= DOCS_LIMIT, (f"docs/ holds {total / 2**20:.2f} MB in {len(files)} files; the limit is "
                                 f"{DOCS_LIMIT / 2**20:.0f} MB. Largest: "
                                 f"{[(str(f.relative_to(ROOT)), f.stat().st_size) for f in biggest]}")


def test_report_header(tmp_path):
    from cloth_env.bench.report import Run

    run = Run("cloth_env.bench.kernel", ["--quick", "--md", "x y.md"])
    out = run.write(tmp_path / "r.md", "| a |\n|---|\n| 1 |")
    text = out.read_text()
    assert text.startswith("**Command:** `") and "python -m cloth_env.bench.kernel --quick --md 'x y.md'" in text
    assert " UTC, " in text and "**Machine:**" in text and "logical CPUs" in text and "| 1 |" in text
    with run.capture() as buf:
        print("captured")
    assert buf.getvalue() == "captured\n"
