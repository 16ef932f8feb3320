"""Result tables of batches: CSV with units in the header, JSON of jsonable values."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

from flexcosim.files import write_atomically
from flexcosim.runs.store import jsonable


def _csv_value(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return value


def write_table(rows: list[dict[str, Any]], path: Path) -> Path:
    """Rows of dicts as a CSV file (union of the keys, first row's order first), atomically."""
    columns: list[str] = []
    for row in rows:
        for column in row:
            if column not in columns:
                columns.append(column)
    text = io.StringIO(newline="")
    writer = csv.writer(text)
    writer.writerow(columns)
    for row in rows:
        writer.writerow([_csv_value(row.get(c)) for c in columns])
    return write_atomically(path, text.getvalue().encode("utf-8"))


def write_json(data: Any, path: Path) -> Path:
    """``data`` (made strict JSON by :func:`jsonable`) as an indented JSON file, atomically."""
    return write_atomically(path, (json.dumps(jsonable(data), indent=1) + "\n").encode("utf-8"))
