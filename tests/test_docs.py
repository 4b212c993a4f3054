"""Doc defects that break for readers: table rows split by a '|' inside a code span, and shell
examples whose "$5" bash would expand (single quotes keep it)."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DOCS = sorted([ROOT / "README.md", *(ROOT / "docs").glob("*.md"), *(ROOT / "recipes").rglob("*.md")])


def test_table_code_spans_escape_pipes():
    bad = [f"{p.relative_to(ROOT)}:{i}: {m.group(0)}"
           for p in DOCS for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
           if line.lstrip().startswith("|")
           for m in re.finditer(r"`[^`]*`", line) if re.search(r"(?<!\\)\|", m.group(0))]
    assert not bad, "write \\| inside a table cell:\n" + "\n".join(bad)


def test_shell_examples_do_not_double_quote_dollar_amounts():
    bad = [f"{p.relative_to(ROOT)}:{i}: {line.strip()}"
           for p in DOCS for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
           if "t2b " in line and re.search(r'"[^"]*\$\d[^"]*"', line)]
    assert not bad, "bash expands $5 inside double quotes; use single quotes:\n" + "\n".join(bad)
