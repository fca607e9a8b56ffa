"""``report.html``: the run's report as one self-contained page a browser opens from disk.

The page holds report.md rendered (markdown-it, tables and all), its tables sortable (a click
on a column's header sorts by it; again, the other way), every figure of ``plots/`` (the PNGs,
embedded as data), and the trials' 3D replay (one replay page with a trial picker, embedded
as the ``srcdoc`` of an iframe). Links to the per-trial replays and animations stay relative
(they work beside the folder's files).
"""

from __future__ import annotations

import base64
import html
from pathlib import Path

__all__ = ["report_html"]

_STYLE = """
body { font: 14px/1.45 sans-serif; max-width: 1200px; margin: 1.5em auto; padding: 0 1em; color: #222; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 13px; }
th, td { border: 1px solid #ccc; padding: 3px 8px; }
th { background: #f2f2f2; cursor: pointer; user-select: none; }
th.sorted-up::after { content: " \\25B2"; } th.sorted-down::after { content: " \\25BC"; }
tr:nth-child(even) td { background: #fafafa; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { color: #555; font-size: 12px; }
iframe.replay { width: 100%; height: 640px; border: 1px solid #ccc; }
code { background: #f4f4f4; padding: 0 3px; }
"""

_SORT_SCRIPT = """
(function () {
  function value(cell) {
    const text = cell.textContent.trim();
    const number = parseFloat(text.replace(/[^0-9eE+\\-.]/g, " ").trim().split(" ")[0]);
    return isNaN(number) ? text.toLowerCase() : number;
  }
  document.querySelectorAll("table").forEach((table) => {
    const headers = table.querySelectorAll("thead th");
    headers.forEach((th, column) => {
      th.addEventListener("click", () => {
        const body = table.tBodies[0];
        const rows = Array.from(body.rows);
        const up = !th.classList.contains("sorted-up");
        rows.sort((a, b) => {
          const x = value(a.cells[column]), y = value(b.cells[column]);
          const order = (typeof x === typeof y) ? (x < y ? -1 : x > y ? 1 : 0) : (typeof x === "number" ? -1 : 1);
          return up ? order : -order;
        });
        headers.forEach((h) => h.classList.remove("sorted-up", "sorted-down"));
        th.classList.add(up ? "sorted-up" : "sorted-down");
        rows.forEach((row) => body.appendChild(row));
      });
    });
  });
  window.wbmpcReport = { ready: true, tables: document.querySelectorAll("table").length };
})();
"""


def _markdown_to_html(text: str) -> str:
    from markdown_it import MarkdownIt

    return MarkdownIt("commonmark", {"html": False}).enable("table").render(text)


def report_html(out_dir: Path, markdown_text: str, replay: str | None = None,
                replay_note: str = "") -> str:
    """The page of ``out_dir``'s report (``markdown_text``: its report.md; ``replay``: the HTML
    of a replay page to embed, or None and ``replay_note`` saying why there is none)."""
    out_dir = Path(out_dir)
    body = _markdown_to_html(markdown_text)
    figures = []
    for png in sorted((out_dir / "plots").glob("*.png")) if (out_dir / "plots").is_dir() else []:
        data = base64.b64encode(png.read_bytes()).decode("ascii")
        figures.append(f'<figure><img alt="{html.escape(png.name)}" src="data:image/png;base64,{data}">'
                       f"<figcaption>plots/{html.escape(png.name)}</figcaption></figure>")
    parts = [body]
    if figures:
        parts += ["<h2>Figures</h2>", *figures]
    parts.append("<h2>3D replay</h2>")
    if replay is not None:
        parts.append('<p>The trials of the report (pick one at the top left; drag to orbit).</p>'
                     f'<iframe class="replay" title="3D replay" srcdoc="{html.escape(replay, quote=True)}"></iframe>')
    else:
        parts.append(f"<p>{html.escape(replay_note or 'No trial has a motion log.')}</p>")
    title = markdown_text.splitlines()[0].lstrip("# ").strip() if markdown_text else "wbmpc report"
    return ("<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title><style>{_STYLE}</style></head><body>\n"
            + "\n".join(parts) + f"\n<script>{_SORT_SCRIPT}</script>\n</body></html>\n")
