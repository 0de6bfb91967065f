"""Figures as the text of docs/performance.md's tables: a stored number, a spread over
rounds, a transcribed figure with its unit, a block's header line and a Markdown table.
Records are read with their numbers as ``Decimal`` (performance_tables.load_record), so a
transcribed figure keeps the digits it was stated with.
"""

from __future__ import annotations

import statistics
from collections.abc import Iterable
from typing import Any


def number(value: Any, spec: str | None = None) -> str:
    """A figure as text: as it is stored (``spec`` None) or formatted by ``spec``."""
    if spec is None:
        return str(value)
    return format(value, spec)


def spread(values: Any, spec: str | None = None) -> str:
    """``median M (lo-hi)`` of a list of values (one per round or run), or of a stored
    spread ``{"median", "min", "max"}`` (any of them may be missing); a bare number as
    it is. A stored ``{"value"}`` is one figure, ``{"of": [n, total]}`` a count, and
    ``approx`` marks a stated approximation (``~``)."""
    if isinstance(values, list):
        if len(values) == 1:
            return number(values[0], spec)
        values = {"median": statistics.median(values), "min": min(values),
                  "max": max(values)}
    if not isinstance(values, dict):
        return number(values, spec)
    prefix = "~" if values.get("approx") else ""
    if "of" in values:  # a count out of a total
        return f"{number(values['of'][0])} of {number(values['of'][1])}"
    if "value" in values:
        return prefix + number(values["value"], spec)
    lo_hi = ""
    if "min" in values:
        lo_hi = f"{number(values['min'], spec)}-{number(values['max'], spec)}"
    if "median" not in values:
        return prefix + lo_hi
    median = f"median {number(values['median'], spec)}"
    return prefix + (f"{median} ({lo_hi})" if lo_hi else median)


def median_of(values: Any) -> Any:
    """The median of a list of values or of a stored spread."""
    if isinstance(values, list):
        return statistics.median(values)
    return values["median"] if isinstance(values, dict) else values


def stated(value: Any, unit: str = "") -> str:
    """A transcribed figure with its unit: a number, ``[lo, hi]`` or a spread."""
    if isinstance(value, list) and len(value) == 2 and not isinstance(value[0], list):
        text = f"{number(value[0])}-{number(value[1])}"
    else:
        text = spread(value)
    return f"{text} {unit}".rstrip() if unit else text


def header(records: Iterable[dict[str, Any]]) -> list[str]:
    """One line per distinct command: what ran, when, on what, under what load."""
    lines = []
    for record in records:
        load = record.get("load_average") or {}
        line = f"`{record['command']}` on {record['date']}, {record['cores']} cores"
        if "start" in load and "end" in load:
            line += (f", load average {number(load['start'])} at the start and "
                     f"{number(load['end'])} at the end")
        elif "range" in load:
            line += f", load average {stated(load['range'])} during it"
        line += "."
        if record.get("source", "measured") != "measured":
            line += f" Transcribed from {record['source']}."
        if line not in lines:
            lines.append(line)
    return lines


def table(columns: list[str], rows: Iterable[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines


def observations(record: dict[str, Any]) -> list[str]:
    """A record's further figures (``observations``), as a two-column table."""
    rows = [[item["figure"], stated(item["value"], item.get("unit", ""))]
            for item in record.get("observations", [])]
    return ["", *table(["figure", "value"], rows)] if rows else []
