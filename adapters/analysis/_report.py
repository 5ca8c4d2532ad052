"""``lsg report``: one self-contained HTML file from an executed analysis notebook.

A small writer of its own rather than nbconvert: nbconvert's templates load MathJax and
require.js from a CDN, which a report opened offline cannot reach. Markdown cells go through
markdown-it (already installed with rich), figures are embedded as ``data:image/png`` URIs,
tables keep the HTML pandas wrote, text outputs become ``<pre>`` blocks and the code of each
cell sits folded in a ``<details>``. No script, no external resource.
"""

from __future__ import annotations

import html
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lsg_db import ValidationError

from ._notebooks import run_notebook

__all__ = ["Report", "render_html", "write_report"]

_STYLE = """
body { font-family: system-ui, sans-serif; max-width: 1100px; margin: 2em auto; padding: 0 1em;
       color: #222; line-height: 1.45; }
img { max-width: 100%; height: auto; display: block; margin: 0.5em 0; }
pre { background: #f6f6f6; padding: 0.6em; overflow-x: auto; font-size: 0.85em; }
details { margin: 0.3em 0; color: #555; } summary { cursor: pointer; font-size: 0.85em; }
table { border-collapse: collapse; font-size: 0.8em; margin: 0.5em 0; }
th, td { border: 1px solid #ccc; padding: 2px 6px; text-align: right; }
th { background: #eee; }
footer { margin-top: 3em; font-size: 0.8em; color: #777; }
"""
_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_SCRIPT = re.compile(r"<script\b.*?</script>", re.DOTALL | re.IGNORECASE)


@dataclass(frozen=True, slots=True)
class Report:
    """What a written report holds."""

    path: Path
    figures: int
    tables: int
    bytes: int


def _markdown(text: str) -> str:
    from markdown_it import MarkdownIt

    return str(MarkdownIt("commonmark").enable("table").render(text))


def _output(o: Any) -> tuple[str, int, int]:
    """HTML of one output, and how many figures and tables it adds."""
    kind = o.get("output_type")
    if kind == "stream":
        return f"<pre>{html.escape(_ANSI.sub('', o.get('text', '')))}</pre>", 0, 0
    if kind == "error":
        trace = _ANSI.sub("", "\n".join(o.get("traceback", [])))
        return f'<pre class="error">{html.escape(trace)}</pre>', 0, 0
    data = o.get("data", {})
    if "image/png" in data:
        png = "".join(data["image/png"].split())
        return f'<img alt="figure" src="data:image/png;base64,{png}">', 1, 0
    if "text/html" in data:
        body = _SCRIPT.sub("", data["text/html"])
        return f"<div>{body}</div>", 0, body.count("<table")
    if "text/plain" in data:
        return f"<pre>{html.escape(data['text/plain'])}</pre>", 0, 0
    return "", 0, 0


def render_html(nb: Any, *, title: str) -> tuple[str, int, int]:
    """The page for an executed notebook: (html, figures, tables)."""
    parts = []
    figures = tables = 0
    for cell in nb.cells:
        if cell.cell_type == "markdown":
            parts.append(_markdown(cell.source))
            continue
        if cell.cell_type != "code" or not cell.source.strip():
            continue
        parts.append(f"<details><summary>code</summary><pre>{html.escape(cell.source)}</pre>"
                     "</details>")
        for o in cell.get("outputs", []):
            chunk, f, t = _output(o)
            parts.append(chunk)
            figures += f
            tables += t
    page = (
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
        f"<title>{html.escape(title)}</title><style>{_STYLE}</style></head><body>\n"
        + "\n".join(parts)
        + "\n<footer>written by <code>lsg report</code> (lsg-db)</footer></body></html>\n"
    )
    return page, figures, tables


def write_report(mission: str | os.PathLike[str], out: str | os.PathLike[str], *,
                 notebook: str = "mission_analysis", timeout: float = 300.0,
                 engine: str | None = None) -> Report:
    """Execute the analysis notebook on a mission and write one self-contained HTML file
    (``engine`` opens the mission with that engine, as ``$LSG_ENGINE`` would).

    Raises
    ------
    MissionNotFoundError
        ``mission`` is not a mission directory.
    ValidationError
        ``out``'s directory does not exist.
    NotebookError
        A cell of the notebook failed.
    """
    target = Path(out)
    if not target.parent.is_dir():
        raise ValidationError(f"cannot write {target}: the directory {target.parent} does not "
                              "exist")
    nb = run_notebook(notebook, mission=mission, timeout=timeout,
                      env={"LSG_ENGINE": engine} if engine else None)
    page, figures, tables = render_html(nb, title=f"lsg report: {Path(mission).name}")
    tmp = target.with_name(target.name + ".tmp")
    tmp.write_text(page, encoding="utf-8")
    os.replace(tmp, target)
    return Report(target, figures, tables, len(page.encode()))
