"""One table, three renderings: a rich table for people, Markdown to paste into a paper or README, CSV for
spreadsheets and scripts.

The rich and Markdown forms round the figures for reading; the CSV form keeps full precision (`repr` of
the float), because it is what scripts compare against other tools. A row may name cells to emphasise
(`EMPHASIS`: the best value of a column, as papers print it), bold in rich and Markdown; a header may hold a
line break, kept in rich and a space elsewhere.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

STYLES = ("rich", "markdown", "csv")
EMPHASIS = "_bold"  # row key: the set of column keys whose cells are printed bold


@dataclass(frozen=True)
class Column:
    """A column: the row key it shows, its header, and how a value reads when rounded."""

    key: str
    header: str
    fmt: str | Callable[[Any], str] = "{}"
    numeric: bool = True

    def text(self, value: Any) -> str:
        if value is None:
            return "–"
        if callable(self.fmt):
            return self.fmt(value)
        return self.fmt.format(value)


def _raw(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def to_csv(rows: Iterable[dict], columns: list[Column]) -> str:
    """CSV with the column keys as header and unrounded values."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow([c.key for c in columns])
    for row in rows:
        writer.writerow([_raw(row.get(c.key)) for c in columns])
    return buf.getvalue()


def _flat(header: str) -> str:
    return header.replace("\n", " ")


def to_markdown(rows: Iterable[dict], columns: list[Column]) -> str:
    """A GitHub-flavoured Markdown table, numbers right-aligned."""
    lines = [
        "| " + " | ".join(_flat(c.header) for c in columns) + " |",
        "|" + "|".join("---:" if c.numeric else ":---" for c in columns) + "|",
    ]
    for row in rows:
        bold = row.get(EMPHASIS, ())
        cells = [c.text(row.get(c.key)).replace("|", "\\|") for c in columns]
        cells = [f"**{t}**" if c.key in bold else t for t, c in zip(cells, columns, strict=True)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def to_rich(rows: Iterable[dict], columns: list[Column], title: str | None = None) -> Any:
    """A rich `Table`, for `console.print`."""
    from rich.table import Table
    from rich.text import Text

    # Text objects, not markup strings: "[m]" in a header is a unit, not a rich style tag.
    table = Table(title=title, show_lines=False)
    for c in columns:
        table.add_column(Text(c.header), justify="right" if c.numeric else "left", no_wrap=True)
    for row in rows:
        bold = row.get(EMPHASIS, ())
        table.add_row(*(Text(c.text(row.get(c.key)), style="bold" if c.key in bold else "") for c in columns))
    return table


def render(rows: list[dict], columns: list[Column], style: str, console: Any, title: str | None = None) -> None:
    """Print the table on `console` in `style` (rich, markdown or csv); plain styles go out unstyled."""
    if style == "rich":
        table = to_rich(rows, columns, title)
        # Never squeeze figures into ellipses: a table wider than the terminal (or than the 80 columns
        # rich assumes for a pipe) is printed at its natural width.
        natural = console.measure(table, options=console.options.update(max_width=1000)).maximum
        if natural <= console.width:
            console.print(table)
        else:
            old = console.width
            console.width = natural  # print(width=…) is capped at the console width; widen it meanwhile
            try:
                console.print(table)
            finally:
                console.width = old
    elif style == "markdown":
        console.out(to_markdown(rows, columns), end="", highlight=False)
    elif style == "csv":
        console.out(to_csv(rows, columns), end="", highlight=False)
    else:
        raise ValueError(f"unknown table style '{style}' (use one of {', '.join(STYLES)})")


def emphasise_best(rows: list[dict], keys: Iterable[str], higher: Iterable[str] = ()) -> None:
    """Mark the best value of each column in `keys` (the lowest; the highest for those in `higher`) for
    bold printing, ties alike, as papers print them; a column with fewer than two values stays plain."""
    larger = set(higher)
    for key in keys:
        present = [r[key] for r in rows if r.get(key) is not None]
        if len(present) < 2:
            continue
        best = (max if key in larger else min)(present)
        for r in rows:
            if r.get(key) == best:
                r.setdefault(EMPHASIS, set()).add(key)


# -- the two tables nfslam prints ------------------------------------------------------------------------------

ATE_COLUMNS = [
    Column("method", "method", numeric=False),
    Column("dataset", "dataset", numeric=False),
    Column("sequence", "seq", numeric=False),
    Column("frames", "frames"),
    Column("ate_m", "ATE [m]", "{:.3f}"),
    Column("ate_percent", "ATE [%]", "{:.2f}"),
    Column("rpe_t_m", "RPE t [m]", "{:.4f}"),
    Column("drift_t_percent", "drift [%]", "{:.2f}"),
    Column("drift_r_deg_per_100m", "drift [°/100m]", "{:.3f}"),
    Column("fps", "fps", "{:.1f}"),
]

MESH_COLUMNS = [
    Column("name", "prediction", numeric=False),
    Column("acc_cm", "Acc [cm]", "{:.2f}"),
    Column("comp_cm", "Comp [cm]", "{:.2f}"),
    Column("cl1_cm", "C-L1 [cm]", "{:.2f}"),
    Column("cl2_cm", "C-L2 [cm]", "{:.2f}"),
    Column("precision_percent", "P [%]", "{:.2f}"),
    Column("recall_percent", "R [%]", "{:.2f}"),
    Column("fscore_percent", "F [%]", "{:.2f}"),
    Column("ignored", "ignored", lambda v: f"{v:d}"),
    Column("pred_points", "pred pts"),
    Column("gt_points", "GT pts"),
]


def ate_row(result: Any) -> dict:
    """One `ATE_COLUMNS` row from an `AteResult` (run or pose file)."""
    p = result.pair
    return {
        "method": p.method,
        "dataset": p.dataset,
        "sequence": p.sequence,
        "frames": result.frames,
        "ate_m": result.ate["rmse"],
        "ate_percent": result.ate_percent,
        "rpe_t_m": None if result.rpe_t is None else result.rpe_t["rmse"],
        "drift_t_percent": None if result.drift is None else result.drift.t_err_percent,
        "drift_r_deg_per_100m": None if result.drift is None else result.drift.r_err_deg_per_100m,
        "fps": p.fps,
    }


def mesh_row(name: str, result: Any) -> dict:
    """One `MESH_COLUMNS` row from a `MeshResult`: distances in cm, shares in %, as papers print them."""

    def cm(v: float) -> float | None:
        return None if v != v else v * 100.0  # NaN (no inlier) prints as a dash

    return {
        "name": name,
        "acc_cm": cm(result.accuracy),
        "comp_cm": cm(result.completeness),
        "cl1_cm": cm(result.chamfer_l1),
        "cl2_cm": cm(result.chamfer_l2),
        "precision_percent": result.precision,
        "recall_percent": result.recall,
        "fscore_percent": result.fscore,
        "ignored": result.ignored,
        "pred_points": result.pred_points,
        "gt_points": result.gt_points,
    }
