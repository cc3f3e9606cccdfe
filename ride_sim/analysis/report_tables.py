"""Tables of a report, written three ways from one definition: Markdown, CSV and HTML.

A :class:`Table` holds raw cell values (floats, ints, strings, None). Markdown and HTML show
numbers to 4 significant digits; CSV keeps 9, so a CSV can be checked against the signals.
``inf`` reads "not settled" in a settling-time column and "inf" elsewhere; None and nan read
"n/a".
"""

from __future__ import annotations

import csv
import html
import io
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ride_sim.core.files import write_text_atomic


@dataclass
class Table:
    """A named table of a report, written as Markdown, HTML and CSV.

    Attributes:
        name: the file stem of its CSV (no spaces).
        title: its heading.
        columns: the column names.
        rows: one list of cells per row (numbers in SI units, as the column names say).
        notes: lines printed under it.
        inf_text: how an infinite value reads (e.g. "not settled").
    """

    name: str  # file stem of the CSV (no spaces)
    title: str
    columns: list[str]
    rows: list[list[Any]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    inf_text: str = "inf"  # how an infinite value reads (e.g. "not settled")

    def add(self, *cells: Any) -> None:
        """Append a row of one cell per column.

        Raises:
            ValueError: the number of cells differs from the number of columns.
        """
        if len(cells) != len(self.columns):
            raise ValueError(
                f"table {self.name}: {len(cells)} cells for {len(self.columns)} columns"
            )
        self.rows.append(list(cells))

    def column(self, name: str) -> list[Any]:
        """The cells of column ``name``, one per row."""
        i = self.columns.index(name)
        return [row[i] for row in self.rows]

    # -- cells ---------------------------------------------------------------------------------
    def text(self, value: Any) -> str:
        """A cell as report text: 4 significant digits, "n/a" for None and NaN, yes/no for booleans.

        An infinite value reads as ``inf_text`` (positive) or "-inf".
        """
        if value is None:
            return "n/a"
        if isinstance(value, bool):
            return "yes" if value else "no"
        if isinstance(value, (int,)) and not isinstance(value, bool):
            return str(value)
        if isinstance(value, float):
            if math.isnan(value):
                return "n/a"
            if math.isinf(value):
                return self.inf_text if value > 0 else "-inf"
            return f"{value:.4g}"
        return str(value)

    @staticmethod
    def csv_text(value: Any) -> str:
        """A cell as CSV text: 9 significant digits, "" for None, 1/0 for booleans, nan, inf."""
        if value is None:
            return ""
        if isinstance(value, bool):
            return "1" if value else "0"
        if isinstance(value, float):
            if math.isnan(value):
                return "nan"
            if math.isinf(value):
                return "inf" if value > 0 else "-inf"
            return f"{value:.9g}"
        return str(value)

    # -- renderings ------------------------------------------------------------------------------
    def markdown(self, level: int = 3) -> str:
        """The table as Markdown: a heading of ``level``, the rows (or "(none)"), the notes."""

        def esc(s: str) -> str:
            return s.replace("|", "\\|")

        lines = [f"{'#' * level} {self.title}", ""]
        if self.rows:
            lines.append("| " + " | ".join(esc(c) for c in self.columns) + " |")
            lines.append(
                "|" + "|".join("---" if i == 0 else "--:" for i in range(len(self.columns))) + "|"
            )
            for row in self.rows:
                lines.append("| " + " | ".join(esc(self.text(v)) for v in row) + " |")
        else:
            lines.append("(none)")
        if self.notes:
            lines.append("")
            lines.extend(f"- {n}" for n in self.notes)
        return "\n".join(lines)

    def csv(self) -> str:
        """The table as CSV text: a header row of the columns, then the rows."""
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(self.columns)
        for row in self.rows:
            writer.writerow([self.csv_text(v) for v in row])
        return buf.getvalue()

    def html(self, level: int = 3) -> str:
        """The table as HTML: a heading of ``level``, the rows (or "(none)"), the notes."""
        out = [f"<h{level}>{html.escape(self.title)}</h{level}>"]
        if self.rows:
            out.append("<table>")
            out.append(
                "<tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in self.columns) + "</tr>"
            )
            for row in self.rows:
                cells = []
                for i, v in enumerate(row):
                    numeric = isinstance(v, (int, float)) and not isinstance(v, bool)
                    cls = ' class="num"' if i and numeric else ""  # words read from the left
                    cells.append(f"<td{cls}>{html.escape(self.text(v))}</td>")
                out.append("<tr>" + "".join(cells) + "</tr>")
            out.append("</table>")
        else:
            out.append("<p>(none)</p>")
        if self.notes:
            out.append(
                "<ul class=\"notes\">"
                + "".join(f"<li>{html.escape(n)}</li>" for n in self.notes)
                + "</ul>"
            )
        return "\n".join(out)


def percent_decrease(without: float | None, with_: float | None) -> float | None:
    """100 (a - b) / a, the seed's "% decrease" (None when a is 0 or either value is missing)."""
    if without is None or with_ is None:
        return None
    a, b = float(without), float(with_)
    if not (math.isfinite(a) and math.isfinite(b)) or a == 0.0:
        return None
    return 100.0 * (a - b) / a


def write_csvs(tables: Sequence[Table], folder: Path, prefix: str = "") -> list[Path]:
    """Write each table as ``folder/<prefix><name>.csv`` (each file whole or not at all).

    Returns:
        The paths written, in the order of ``tables``.
    """
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for t in tables:
        path = folder / f"{prefix}{t.name}.csv"
        write_text_atomic(path, t.csv())
        paths.append(path)
    return paths


HTML_STYLE = """
body { font-family: sans-serif; max-width: 1200px; margin: 2em auto; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1em 0; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 0.2em 0.5em; }
th { background: #eee; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
ul.notes { font-size: 0.85em; color: #444; }
img { max-width: 100%; border: 1px solid #ddd; margin: 0.3em 0; }
pre { background: #f6f6f6; padding: 0.5em; }
"""


def html_page(title: str, body: Sequence[str]) -> str:
    """A complete HTML page of ``title`` (also its ``<h1>``) and the ``body`` fragments."""
    return (
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\">"
        f"<title>{html.escape(title)}</title><style>{HTML_STYLE}</style></head><body>\n"
        f"<h1>{html.escape(title)}</h1>\n" + "\n".join(body) + "\n</body></html>\n"
    )


def html_paragraphs(lines: Sequence[str]) -> str:
    """One ``<p>`` per line, escaped."""
    return "\n".join(f"<p>{html.escape(line)}</p>" for line in lines)


def html_list(lines: Sequence[str]) -> str:
    """A ``<ul>`` of the lines, escaped."""
    return "<ul>" + "".join(f"<li>{html.escape(line)}</li>" for line in lines) + "</ul>"


def html_figure(relpath: str, caption: str) -> str:
    """A ``<figure>`` of the image at ``relpath`` with ``caption``, escaped."""
    return (
        f"<figure><img src=\"{html.escape(relpath)}\" alt=\"{html.escape(caption)}\">"
        f"<figcaption>{html.escape(caption)}</figcaption></figure>"
    )
