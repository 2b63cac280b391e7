"""MkDocs hook: fold each measured table's provenance header into a collapsible "Provenance" block.

Every output file the pages include (``docs/results/*.md``) starts with its provenance: a paragraph
``**Command:** ...`` / ``**Run:** ... **Machine:** ... **Software:** ...`` written by
``cloth_env/bench/report.py``, or ``**Stored record:** ...`` for records cut from an old revision.
The files keep it (a test checks it is there); on the site this hook wraps that paragraph in the
same HTML as Material's ``??? info "Provenance"`` admonition (``pymdownx.details``), so the table
reads first and the command, run, machine and software are one click away.
"""

import re

_HEADER = re.compile(r"<p><strong>(?:Command|Stored record):</strong>.*?</p>", re.S)


def _fold(m: re.Match) -> str:
    return f'<details class="info">\n<summary>Provenance</summary>\n{m.group(0)}\n</details>'


def on_page_content(html: str, **kwargs) -> str:
    return _HEADER.sub(_fold, html)
