"""The manual holds together: every relative link and figure of README.md and docs/*.md points
at a file that exists, the README's topic table is the one of eha_msgs_py/contract.py, every
topic of the contract is in it, and the README stays a short front door."""

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
CONTRACT = ROOT / "eha_msgs_py" / "contract.py"
README_MAX_BYTES = 8192
TABLE_HEADER = "| topic | type | from -> to | content (SI) |"

FENCE = re.compile(r"^```.*?^```", re.MULTILINE | re.DOTALL)
CODE_SPAN = re.compile(r"`[^`\n]*`")
LINK = re.compile(r"!?\[[^\]]*\]\(\s*([^)\s]+)(?:\s+\"[^\"]*\")?\s*\)")
EXTERNAL = ("http://", "https://", "mailto:")


def pages() -> list[Path]:
    return [README, *sorted(DOCS.glob("*.md"))]


def link_targets(text: str) -> list[str]:
    """The targets of the markdown links and images of a text, outside code."""
    prose = CODE_SPAN.sub("", FENCE.sub("", text))
    return LINK.findall(prose)


def broken_links(text: str, base: Path) -> list[str]:
    """The relative links of a text (read from the folder `base`) whose file does not exist.
    Web and mail links and links to an anchor of the same page are not checked; an anchor
    after a path is cut off."""
    broken = []
    for target in link_targets(text):
        if target.startswith(EXTERNAL) or target.startswith("#"):
            continue
        path = target.split("#", 1)[0]
        if not (base / path).exists():
            broken.append(target)
    return broken


def table_rows(text: str, header: str = TABLE_HEADER) -> list[str]:
    """The lines of the first markdown table with this header line, header included."""
    lines = text.splitlines()
    start = lines.index(header)
    rows = []
    for line in lines[start:]:
        if not line.startswith("|"):
            break
        rows.append(line)
    return rows


def contract_table() -> list[str]:
    doc = ast.get_docstring(ast.parse(CONTRACT.read_text()))
    assert doc, "eha_msgs_py/contract.py has no module docstring"
    return table_rows(doc)


def string_constants(path: Path) -> dict[str, str]:
    """The top-level names of a module bound to a string constant."""
    out = {}
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Assign):
            targets, value = node.targets, node.value
        elif isinstance(node, ast.AnnAssign) and node.value is not None:
            targets, value = [node.target], node.value
        else:
            continue
        if isinstance(value, ast.Constant) and isinstance(value.value, str):
            out |= {t.id: value.value for t in targets if isinstance(t, ast.Name)}
    return out


def contract_topics() -> dict[str, str]:
    """The topic constants of the contract: its top-level names bound to a string that starts
    with /, its own or taken by `from .module import NAME` from a module of its package."""
    names = string_constants(CONTRACT)
    for node in ast.parse(CONTRACT.read_text()).body:
        if isinstance(node, ast.ImportFrom) and node.level == 1 and node.module:
            source = CONTRACT.parent / f"{node.module.replace('.', '/')}.py"
            if source.is_file():
                theirs = string_constants(source)
                names |= {a.asname or a.name: theirs[a.name] for a in node.names if a.name in theirs}
    return {name: value for name, value in names.items() if value.startswith("/")}


def test_every_relative_link_and_figure_resolves():
    broken = {str(p.relative_to(ROOT)): bad for p in pages()
              if (bad := broken_links(p.read_text(), p.parent))}
    assert not broken, f"links to missing files: {broken}"


def test_the_link_checker_finds_a_broken_link(tmp_path):
    (tmp_path / "figures").mkdir()
    (tmp_path / "figures" / "there.png").write_bytes(b"")
    (tmp_path / "page.md").write_text("# Page\n")
    text = ("[ok](page.md) [ok](page.md#a-section) ![ok](figures/there.png) [web](https://example.com/x.md) "
            "[mail](mailto:someone@example.com) [here](#a-section) `[code](nowhere.md)`\n"
            "```\n[fenced](nowhere.md)\n```\n"
            "[missing](nowhere.md) ![missing figure](figures/not_there.png) [missing](gone.md#top)\n")
    assert broken_links(text, tmp_path) == ["nowhere.md", "figures/not_there.png", "gone.md#top"]


def test_the_readme_topic_table_is_the_contract_s():
    ours, theirs = table_rows(README.read_text()), contract_table()
    assert len(theirs) > 2, "no topic table in the docstring of eha_msgs_py/contract.py"
    assert ours == theirs


def test_every_topic_of_the_contract_is_in_the_table():
    topics = contract_topics()
    assert len(topics) >= 10, topics  # the parse found the constants
    listed = set()
    for row in contract_table()[2:]:
        first_cell = row.strip("|").split("|")[0]
        listed |= {name.strip().strip("`") for name in first_cell.split(",")}
    missing = {name: topic for name, topic in topics.items() if topic not in listed}
    assert not missing, f"topics of eha_msgs_py/contract.py not in its table: {missing}"


def test_the_readme_is_a_short_front_door():
    size = len(README.read_bytes())
    assert size <= README_MAX_BYTES, f"README.md is {size} bytes, at most {README_MAX_BYTES}"
    first_block = FENCE.search(README.read_text()).group(0)
    assert "make demo" in first_block and "make test" in first_block


def test_every_page_has_a_title_and_says_what_it_holds_and_the_readme_links_it():
    readme_links = {t.split("#", 1)[0] for t in link_targets(README.read_text())}
    for page in sorted(DOCS.glob("*.md")):
        lines = page.read_text().splitlines()
        assert lines[0].startswith("# ") and lines[1] == "" and lines[2].strip(), page.name
        assert f"docs/{page.name}" in readme_links, f"README.md does not link docs/{page.name}"


def test_the_detector_example_scores_the_reference_bag(monkeypatch, capsys):
    """The code block of docs/fault_injection.md, run as it is: no false alarm in either run,
    the growing leakage found within a second of its start (the ground truth's)."""
    text = (DOCS / "fault_injection.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    monkeypatch.chdir(ROOT)
    scope: dict = {}
    exec(compile(code, "fault_injection.md", "exec"), scope)  # noqa: S102 - the doc's example
    scores = scope["scores"]
    assert scores["healthy"]["false_alarms"] == 0 and scores["healthy"]["fault_at_s"] == float("inf")
    leaking = scores["leaking"]
    assert leaking["fault_at_s"] == 3.0 and leaking["false_alarms"] == 0
    assert 0.2 < leaking["delay_s"] < 1.0
    assert "leaking" in capsys.readouterr().out
