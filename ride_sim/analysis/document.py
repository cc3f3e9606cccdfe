"""A report as one list of blocks, rendered as Markdown and as HTML from the same blocks.

A report is built once (``doc.heading(...)``, ``doc.table(...)``, ...); :meth:`Document.markdown`
and :meth:`Document.html` render it. Markdown: the title as ``# title``, then each block followed
by a blank line. HTML: one page (:func:`~ride_sim.analysis.report_tables.html_page`).
"""

from __future__ import annotations

import html
from dataclasses import dataclass, field
from typing import Sequence

from ride_sim.analysis.report_tables import Table, html_figure, html_list, html_page


@dataclass
class Heading:
    """A heading of ``level`` (2: a section)."""

    text: str
    level: int = 2

    def markdown(self) -> list[str]:
        """Markdown lines: ``#`` x level, the text, a blank line."""
        return [f"{'#' * self.level} {self.text}", ""]

    def html(self) -> str:
        """HTML: An ``<hN>`` element."""
        return f"<h{self.level}>{html.escape(self.text)}</h{self.level}>"


@dataclass
class Paragraph:
    """A paragraph of plain text (escaped in HTML)."""

    text: str

    def markdown(self) -> list[str]:
        """Markdown lines: The text and a blank line."""
        return [self.text, ""]

    def html(self) -> str:
        """HTML: A ``<p>`` element."""
        return f"<p>{html.escape(self.text)}</p>"


@dataclass
class Bullets:
    """An unordered list of plain-text items."""

    items: Sequence[str]

    def markdown(self) -> list[str]:
        """Markdown lines: One ``- item`` line per item, a blank line."""
        return [f"- {item}" for item in self.items] + [""]

    def html(self) -> str:
        """HTML: A ``<ul>`` element."""
        return html_list(self.items)


@dataclass
class Numbered:
    """A numbered list (1., 2., ...)."""

    items: Sequence[str]

    def markdown(self) -> list[str]:
        """Markdown lines: One ``N. item`` line per item, a blank line."""
        return [f"{i}. {item}" for i, item in enumerate(self.items, 1)] + [""]

    def html(self) -> str:
        """HTML: An ``<ol>`` element."""
        return "<ol>" + "".join(f"<li>{html.escape(item)}</li>" for item in self.items) + "</ol>"


@dataclass
class Links:
    """A paragraph of links: ``lead`` followed by the (target, text) pairs, comma separated."""

    lead: str
    items: Sequence[tuple[str, str]]

    def markdown(self) -> list[str]:
        """Markdown lines: the lead, the links ``[text](target)`` comma separated, a blank line."""
        return [self.lead + ", ".join(f"[{text}]({target})" for target, text in self.items), ""]

    def html(self) -> str:
        """HTML: A ``<p>`` of the lead and ``<a>`` links."""
        links = ", ".join(
            f'<a href="{html.escape(target)}">{html.escape(text)}</a>'
            for target, text in self.items
        )
        return f"<p>{html.escape(self.lead)}{links}</p>"


@dataclass
class TableBlock:
    """A :class:`~ride_sim.analysis.report_tables.Table`, with its title and notes."""

    table: Table

    def markdown(self) -> list[str]:
        """Markdown lines: The table's Markdown and a blank line."""
        return [self.table.markdown() + "\n"]

    def html(self) -> str:
        """HTML: The table's HTML."""
        return self.table.html()


@dataclass
class Figures:
    """Figures as (path relative to the report, caption)."""

    items: Sequence[tuple[str, str]]

    def markdown(self) -> list[str]:
        """Markdown lines: One image ``![caption](path)`` per figure, a blank line."""
        return [f"![{caption}]({path})" for path, caption in self.items] + [""]

    def html(self) -> str:
        """HTML: One ``<figure>`` per figure."""
        return "\n".join(html_figure(path, caption) for path, caption in self.items)


Block = Heading | Paragraph | Bullets | Numbered | Links | TableBlock | Figures


@dataclass
class Document:
    """A report: a title and its blocks, in order.

    Build it with the chaining methods (each appends a block and returns the document), then render
    it with :meth:`markdown` or :meth:`html`.
    """

    title: str
    blocks: list[Block] = field(default_factory=list)

    def heading(self, text: str, level: int = 2) -> Document:
        """Append a heading of ``level``; return the document (for chaining)."""
        self.blocks.append(Heading(text, level))
        return self

    def paragraph(self, text: str) -> Document:
        """Append a paragraph; return the document (for chaining)."""
        self.blocks.append(Paragraph(text))
        return self

    def bullets(self, items: Sequence[str]) -> Document:
        """Append a bulleted list of ``items``; return the document (for chaining)."""
        self.blocks.append(Bullets(list(items)))
        return self

    def numbered(self, items: Sequence[str]) -> Document:
        """Append a numbered list of ``items``; return the document (for chaining)."""
        self.blocks.append(Numbered(list(items)))
        return self

    def links(self, lead: str, items: Sequence[tuple[str, str]]) -> Document:
        """Append a line of links: ``lead``, then (target, text) ``items``; return the document."""
        self.blocks.append(Links(lead, list(items)))
        return self

    def table(self, table: Table) -> Document:
        """Append a table; return the document (for chaining)."""
        self.blocks.append(TableBlock(table))
        return self

    def figures(self, items: Sequence[tuple[str, str]]) -> Document:
        """Append figures: (relative path, caption) ``items``; return the document."""
        self.blocks.append(Figures(list(items)))
        return self

    def section(self, title: str, items: Sequence[str]) -> Document:
        """A heading and its bullet list, left out when there is nothing to list."""
        if items:
            self.heading(title).bullets(items)
        return self

    def markdown(self) -> str:
        """The report as Markdown: ``# title``, then each block followed by a blank line."""
        lines = [f"# {self.title}", ""]
        for block in self.blocks:
            lines += block.markdown()
        return "\n".join(lines)

    def html(self) -> str:
        """The report as one HTML page (:func:`~ride_sim.analysis.report_tables.html_page`)."""
        return html_page(self.title, [block.html() for block in self.blocks])
