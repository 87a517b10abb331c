"""The text of a raw file as rows of fields, each known by its line number; a row of the wrong
width is quarantined alone (a library reader would reject or skip it without its line)."""

from __future__ import annotations

import csv
import io

import numpy as np
import pandas as pd

from .quarantine import Source


def numbered_lines(text: str) -> tuple[np.ndarray, list[str]]:
    """The non-blank lines of ``text`` with their 1-based line numbers."""
    numbered = [(n, line) for n, line in enumerate(text.splitlines(), start=1) if line.strip()]
    return np.array([n for n, _ in numbered], dtype=np.int64), [line for _, line in numbered]


def line_fields(line: str, comma: bool) -> list[str]:
    """One line's fields: CSV (quotes honoured within the line) or whitespace separated."""
    return [f.strip() for f in (next(csv.reader([line]), []) if comma else line.split())]


def field_table(
    texts: list[str], lines: np.ndarray, columns: list[str], comma: bool, source: Source
) -> pd.DataFrame:
    """The rows as a table of strings with their ``_line``; rows of another width are quarantined.

    Without quotes a line's width is its separator count, and the rows of the right width go
    through pandas' C parser in one piece (one line is one row); with quotes each line is parsed
    alone, so a broken quote spoils its own line only.
    """
    quoted = comma and any('"' in t for t in texts)
    if quoted:
        split = [line_fields(t, comma) for t in texts]
        width = np.array([len(f) for f in split], dtype=np.int64)
    elif comma:
        width = np.array([t.count(",") + 1 for t in texts], dtype=np.int64)
    else:
        width = np.array([len(t.split()) for t in texts], dtype=np.int64)
    wrong = width != len(columns)
    source.reject(
        pd.DataFrame({"_line": lines}),
        wrong,
        lambda where: [f"{w} fields, expected {len(columns)} as the header" for w in width[where]],
    )
    good = [t for t, w in zip(texts, wrong, strict=True) if not w]
    if not good:
        table = pd.DataFrame({c: pd.Series(dtype=str) for c in columns})
    elif quoted:
        table = pd.DataFrame(
            [f for f, w in zip(split, wrong, strict=True) if not w], columns=columns
        )
    else:
        table = pd.read_csv(
            io.StringIO("\n".join(good)),
            sep="," if comma else r"\s+",
            header=None,
            names=columns,
            dtype=str,
            keep_default_na=False,
            skip_blank_lines=False,
        )
    table["_line"] = lines[~wrong]
    return table
