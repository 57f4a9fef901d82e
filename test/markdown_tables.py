# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Reading the tables of the project's markdown documents in tests."""

from __future__ import annotations


def table_rows(text: str, marker: str) -> list[list[str]]:
    """The cells of the data rows (header and rule left out) of the first markdown table
    whose header line starts with marker, or that follows the first line starting with it."""
    lines = text.splitlines()
    at = next((i for i, line in enumerate(lines) if line.startswith(marker)), None)
    assert at is not None, f'no line starting with {marker!r}'
    start = next(i for i in range(at, len(lines)) if lines[i].startswith('|'))
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith('|'):
            break
        rows.append([c.strip() for c in line.strip().strip('|').split('|')])
    return rows
