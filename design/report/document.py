"""The report's document: headings, paragraphs, lists, tables and images as a list of blocks.

The report is built once and rendered twice (:meth:`Doc.markdown`, :meth:`Doc.html`), so
``report.md`` and ``report.html`` carry the same text and tables.
"""

from __future__ import annotations

import html
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

__all__ = ["Doc"]


_CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;max-width:80rem;margin:2rem auto;
padding:0 1rem;line-height:1.45;color:#1d1d1f;background:#fff}
h1{border-bottom:2px solid #355c7d;padding-bottom:.3rem}h2{margin-top:2.2rem;color:#355c7d;
border-bottom:1px solid #ddd}h3{margin-top:1.4rem}
.wrap{overflow-x:auto}table{border-collapse:collapse;margin:.6rem 0 1rem;font-size:.86rem}
th,td{border:1px solid #c8c8c8;padding:.22rem .5rem;text-align:left;vertical-align:top}
th{background:#eef2f6}tr:nth-child(even) td{background:#fafafa}
td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
img{max-width:100%;border:1px solid #ddd;margin:.4rem 0}figcaption{font-size:.85rem;color:#555}
code{background:#f3f3f3;padding:0 .2rem;border-radius:3px}
li{margin:.25rem 0}strong{color:#102a43}
""".strip()


@dataclass(frozen=True)
class _Heading:
    level: int
    text: str


@dataclass(frozen=True)
class _Para:
    text: str


@dataclass(frozen=True)
class _List:
    items: tuple[str, ...]


@dataclass(frozen=True)
class _Table:
    headers: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]


@dataclass(frozen=True)
class _Image:
    file: str
    caption: str


_Block = _Heading | _Para | _List | _Table | _Image


class Doc:
    """A report document: blocks appended in order, rendered to Markdown or to HTML."""

    def __init__(self) -> None:
        self.blocks: list[_Block] = []

    def h(self, level: int, text: str) -> None:
        """A heading of ``level`` (1 the title)."""
        self.blocks.append(_Heading(level, text))

    def p(self, text: str) -> None:
        """A paragraph."""
        self.blocks.append(_Para(text))

    def ul(self, items: Sequence[str]) -> None:
        """A bullet list (nothing when ``items`` is empty)."""
        if items:
            self.blocks.append(_List(tuple(items)))

    def table(self, headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
        """A table; every cell is shown as ``str`` of its value."""
        self.blocks.append(
            _Table(tuple(map(str, headers)), tuple(tuple(map(str, r)) for r in rows))
        )

    def image(self, file: str, caption: str) -> None:
        """A figure: ``file`` relative to the report folder, with its caption."""
        self.blocks.append(_Image(file, caption))

    def markdown(self) -> str:
        """The blocks as Markdown (``report.md``)."""
        out: list[str] = []
        for b in self.blocks:
            if isinstance(b, _Heading):
                out.append(f"{'#' * b.level} {b.text}")
            elif isinstance(b, _Para):
                out.append(b.text)
            elif isinstance(b, _List):
                out.append("\n".join(f"- {item}" for item in b.items))
            elif isinstance(b, _Table):
                lines = [_md_row(b.headers), "|" + "|".join("---" for _ in b.headers) + "|"]
                lines += [_md_row(r) for r in b.rows]
                out.append("\n".join(lines))
            else:
                out.append(f"![{b.caption}]({b.file})\n\n*{b.caption}*")
        return "\n\n".join(out) + "\n"

    def html(self, title: str) -> str:
        """The blocks as one self-contained HTML page (``report.html``)."""
        body: list[str] = []
        for b in self.blocks:
            if isinstance(b, _Heading):
                body.append(f"<h{b.level}>{_inline(b.text)}</h{b.level}>")
            elif isinstance(b, _Para):
                body.append(f"<p>{_inline(b.text)}</p>")
            elif isinstance(b, _List):
                items = "".join(f"<li>{_inline(item)}</li>" for item in b.items)
                body.append(f"<ul>{items}</ul>")
            elif isinstance(b, _Table):
                head = "".join(f"<th>{html.escape(h)}</th>" for h in b.headers)
                rows = "".join(
                    "<tr>" + "".join(_html_cell(c) for c in r) + "</tr>\n" for r in b.rows
                )
                body.append(
                    f'<div class="wrap"><table>\n<thead><tr>{head}</tr></thead>\n'
                    f"<tbody>\n{rows}</tbody></table></div>"
                )
            else:
                alt = html.escape(b.caption, quote=True)
                body.append(
                    f'<figure><img src="{html.escape(b.file, quote=True)}" alt="{alt}">'
                    f"<figcaption>{_inline(b.caption)}</figcaption></figure>"
                )
        return (
            '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
            '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
            f"<title>{html.escape(title)}</title>\n<style>\n{_CSS}\n</style>\n</head>\n<body>\n"
            + "\n".join(body)
            + "\n</body>\n</html>\n"
        )


def _md_row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(c.replace("|", "\\|").replace("\n", " ") for c in cells) + " |"


def _inline(text: str) -> str:
    """Escaped text with ``**bold**`` and ```code``` spans as HTML."""
    out = html.escape(text, quote=False)
    out = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", out)
    return re.sub(r"`([^`]+)`", r"<code>\1</code>", out)


_NUMERIC = re.compile(r"^[-+−]?(\d|∞|n/a$)")


def _html_cell(text: str) -> str:
    cls = ' class="num"' if _NUMERIC.match(text) else ""
    return f"<td{cls}>{html.escape(text, quote=False)}</td>"
