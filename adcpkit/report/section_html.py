"""The calibration section as one self-contained HTML page (images inlined, no script, no
external resource), readable offline in any browser.

The tables are the run folder's Markdown renderings (``tables/table3.md``, ``table4.md``, as
the notebooks wrote them with :mod:`adcpkit.report.tables`), turned into HTML tables; the
figures are the run folder's PNGs, inlined as ``data:`` URIs.
"""

from __future__ import annotations

import base64
import html

from adcpkit.report.section_text import TABLES, Paragraph, RunRecord

__all__ = ["html_page", "markdown_table_html"]

_CSS = """
body { font-family: Georgia, 'DejaVu Serif', serif; max-width: 52em; margin: 2em auto; padding: 0 1em;
       line-height: 1.45; color: #111; }
h1 { font-size: 1.5em; } h2 { font-size: 1.15em; margin-top: 1.6em; }
table { border-collapse: collapse; margin: 0.6em auto; font-size: 0.8em; }
.table-wrap { overflow-x: auto; margin: 1em 0; }
thead th { border-top: 2px solid #000; border-bottom: 1px solid #000; padding: 0.25em 0.6em; }
tbody td { padding: 0.2em 0.6em; text-align: right; white-space: nowrap; }
tbody td:first-child { text-align: left; }
tbody tr:last-child td { border-bottom: 2px solid #000; }
figure { margin: 1.5em 0; } figure img { width: 100%; height: auto; }
figcaption, caption { font-size: 0.9em; text-align: left; margin: 0.4em 0; caption-side: top; }
.notes { font-size: 0.85em; } .meta { color: #555; font-size: 0.85em; }
"""


def markdown_table_html(text: str, caption: str | None = None) -> str:
    """A GitHub-flavoured Markdown pipe table (as :func:`adcpkit.report.tables.markdown_table`
    writes it) as an HTML ``<table>``; lines around the table become notes below it.

    Parameters
    ----------
    text : str
        Markdown: one pipe table (header, ``|---|`` rule, rows), optionally with text lines
        before or after it.
    caption : str, optional
        Table caption (plain text).
    """
    rows, notes = [], []
    for line in text.splitlines():
        s = line.strip()
        if s.startswith("|") and s.endswith("|"):
            cells = [c.strip() for c in s[1:-1].split("|")]
            if not all(set(c) <= set("-: ") for c in cells):
                rows.append(cells)
        elif s:
            notes.append(s)
    out = ["<div class=\"table-wrap\"><table>"]
    if caption:
        out.append(f"<caption>{html.escape(caption)}</caption>")
    if rows:
        out.append("<thead><tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in rows[0]) + "</tr></thead>")
        out.append("<tbody>" + "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>"
                                       for r in rows[1:]) + "</tbody>")
    out.append("</table></div>")
    if notes:
        out.append("<div class=\"notes\">" + "".join(f"<p>{html.escape(n)}</p>" for n in notes) + "</div>")
    return "\n".join(out)


_FORMULA_HTML = {"e^(iφ)": "e<sup><i>i</i>φ</sup>"}


def _text_html(text: str) -> str:
    out = html.escape(text)
    for plain, marked in _FORMULA_HTML.items():
        out = out.replace(html.escape(plain), marked)
    return out


def _paragraphs_html(paragraphs: list[Paragraph]) -> list[str]:
    out, last = [], None
    for p in paragraphs:
        if p.heading != last:
            out.append(f"<h2>{html.escape(p.heading)}</h2>")
            last = p.heading
        out.append(f"<p>{_text_html(p.text)}</p>")
    return out


def html_page(rec: RunRecord, paragraphs: list[Paragraph], *, title: str, meta: str) -> str:
    """The section as one HTML page.

    Parameters
    ----------
    rec : RunRecord
        The run folder's contents (:func:`adcpkit.report.section_text.read_run_folder`).
    paragraphs : list of Paragraph
        The text (:func:`adcpkit.report.section_text.section_paragraphs`).
    title : str
        Page title and heading.
    meta : str
        One line under the heading (run id, software version).
    """
    body = [f"<h1>{html.escape(title)}</h1>", f"<p class=\"meta\">{html.escape(meta)}</p>",
            *_paragraphs_html(paragraphs)]
    if rec.tables:
        body.append("<h2>Tables</h2>")
    for entry in TABLES:
        if entry.stem in rec.tables:
            body.append(markdown_table_html(rec.tables[entry.stem][0],
                                            caption=f"Table {entry.number}. {entry.caption}"))
    if rec.figures:
        body.append("<h2>Figures</h2>")
    for i, (entry, path) in enumerate(rec.figures, start=1):
        data = base64.b64encode(path.read_bytes()).decode("ascii")
        body.append(f"<figure id=\"figure-{i}\"><img src=\"data:image/png;base64,{data}\" "
                    f"alt=\"{html.escape(entry.title)}\"><figcaption>Figure {i}. {html.escape(entry.title)}. "
                    f"{_text_html(entry.caption)}</figcaption></figure>")
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
            f"<title>{html.escape(title)}</title>\n<link rel=\"icon\" href=\"data:,\">\n"
            f"<style>{_CSS}</style>\n</head>\n<body>\n" + "\n".join(body) + "\n</body>\n</html>\n")
