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
    text: str
    level: int = 2

    def markdown(self) -> list[str]:
        return [f"{'#' * self.level} {self.text}", ""]

    def html(self) -> str:
        return f"<h{self.level}>{html.escape(self.text)}</h{self.level}>"


@dataclass
class Paragraph:
    text: str

    def markdown(self) -> list[str]:
        return [self.text, ""]

    def html(self) -> str:
        return f"<p>{html.escape(self.text)}</p>"


@dataclass
class Bullets:
    items: Sequence[str]

    def markdown(self) -> list[str]:
        return [f"- {item}" for item in self.items] + [""]

    def html(self) -> str:
        return html_list(self.items)


@dataclass
class Numbered:
    """A numbered list (1., 2., ...)."""

    items: Sequence[str]

    def markdown(self) -> list[str]:
        return [f"{i}. {item}" for i, item in enumerate(self.items, 1)] + [""]

    def html(self) -> str:
        return "<ol>" + "".join(f"<li>{html.escape(item)}</li>" for item in self.items) + "</ol>"


@dataclass
class Links:
    """A paragraph of links: ``lead`` followed by the (target, text) pairs, comma separated."""

    lead: str
    items: Sequence[tuple[str, str]]

    def markdown(self) -> list[str]:
        return [self.lead + ", ".join(f"[{text}]({target})" for target, text in self.items), ""]

    def html(self) -> str:
        links = ", ".join(
            f'<a href="{html.escape(target)}">{html.escape(text)}</a>'
            for target, text in self.items
        )
        return f"<p>{html.escape(self.lead)}{links}</p>"


@dataclass
class TableBlock:
    table: Table

    def markdown(self) -> list[str]:
        return [self.table.markdown() + "\n"]

    def html(self) -> str:
        return self.table.html()


@dataclass
class Figures:
    """Figures as (path relative to the report, caption)."""

    items: Sequence[tuple[str, str]]

    def markdown(self) -> list[str]:
        return [f"![{caption}]({path})" for path, caption in self.items] + [""]

    def html(self) -> str:
        return "\n".join(html_figure(path, caption) for path, caption in self.items)


Block = Heading | Paragraph | Bullets | Numbered | Links | TableBlock | Figures


@dataclass
class Document:
    title: str
    blocks: list[Block] = field(default_factory=list)

    def heading(self, text: str, level: int = 2) -> Document:
        self.blocks.append(Heading(text, level))
        return self

    def paragraph(self, text: str) -> Document:
        self.blocks.append(Paragraph(text))
        return self

    def bullets(self, items: Sequence[str]) -> Document:
        self.blocks.append(Bullets(list(items)))
        return self

    def numbered(self, items: Sequence[str]) -> Document:
        self.blocks.append(Numbered(list(items)))
        return self

    def links(self, lead: str, items: Sequence[tuple[str, str]]) -> Document:
        self.blocks.append(Links(lead, list(items)))
        return self

    def table(self, table: Table) -> Document:
        self.blocks.append(TableBlock(table))
        return self

    def figures(self, items: Sequence[tuple[str, str]]) -> Document:
        self.blocks.append(Figures(list(items)))
        return self

    def section(self, title: str, items: Sequence[str]) -> Document:
        """A heading and its bullet list, left out when there is nothing to list."""
        if items:
            self.heading(title).bullets(items)
        return self

    def markdown(self) -> str:
        lines = [f"# {self.title}", ""]
        for block in self.blocks:
            lines += block.markdown()
        return "\n".join(lines)

    def html(self) -> str:
        return html_page(self.title, [block.html() for block in self.blocks])
