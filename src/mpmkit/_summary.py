"""A summary table: one object, rendered as text for a terminal, HTML for a report, CSV.

Every result of the package summarises itself as a `Summary` (``summary()``).
"""

from __future__ import annotations

import html
import io
import textwrap
from dataclasses import dataclass, field

__all__ = ["Summary"]


@dataclass(frozen=True)
class Summary:
    """A titled table with notes; the terminal and the report render the same object.

    Every result's ``summary()`` returns one (`Record`, `PMRResult`, `PCCResult`, …).

    Parameters
    ----------
    title : str
        One line above the table.
    header : tuple of str
        Column names.
    rows : tuple of tuple of str
        The cells, already formatted.
    notes : tuple of str
        Paragraphs below the table.

    Examples
    --------
    >>> s = Summary("Gains", ("channel", "ratio"), (("PSE/CFF", "1.05"),), ("a note",))
    >>> print(s.as_text())
    Gains
    channel  ratio
    --------------
    PSE/CFF  1.05
    a note
    >>> s.to_pandas().shape
    (1, 2)
    """

    title: str
    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    notes: tuple[str, ...] = field(default=())

    def as_text(self, width: int = 100) -> str:
        """The table for a terminal, at most ``width`` columns where it can be: a row too
        wide is printed on two lines (each cell's first word, then the rest beneath it),
        and the notes are wrapped."""
        rows = [tuple(r) for r in self.rows]
        lines = self._lines([self.header], rows)
        if max(map(len, lines)) > width:

            def halves(r: tuple[str, ...]) -> list[tuple[str, ...]]:
                parts = [c.split(" ", 1) for c in r]
                return [
                    tuple(p[0] for p in parts),
                    tuple(p[1] if len(p) > 1 else "" for p in parts),
                ]

            body = [h for r in rows for h in halves(r) if any(h)]
            lines = self._lines(halves(self.header), body)
        out = [self.title, *lines]
        for note in self.notes:
            out += textwrap.wrap(note, width, subsequent_indent="  ", break_on_hyphens=False)
        return "\n".join(out)

    @staticmethod
    def _lines(heads: list[tuple[str, ...]], rows: list[tuple[str, ...]]) -> list[str]:
        every = [*heads, *rows]
        widths = [max(len(r[k]) for r in every) for k in range(len(heads[0]))]

        def fmt(r: tuple[str, ...]) -> str:
            return "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip()

        rule = "-" * (sum(widths) + 2 * (len(widths) - 1))
        return [*map(fmt, heads), rule, *map(fmt, rows)]

    def as_html(self) -> str:
        head = "".join(f"<th>{html.escape(h)}</th>" for h in self.header)
        body = "".join(
            "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in self.rows
        )
        notes = "".join(f"<p class='note'>{html.escape(n)}</p>" for n in self.notes)
        return (
            f"<table class='summary'><caption>{html.escape(self.title)}</caption>"
            f"<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>{notes}"
        )

    def as_csv(self) -> str:
        import csv

        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(self.header)
        w.writerows(self.rows)
        return buf.getvalue()

    def to_pandas(self):
        """The table as a `pandas.DataFrame` of text cells, one column per header name.

        Returns
        -------
        pandas.DataFrame
        """
        import pandas as pd

        return pd.DataFrame([list(r) for r in self.rows], columns=list(self.header))

    def __str__(self) -> str:
        return self.as_text()
