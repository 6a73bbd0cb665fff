"""pandera schemas generated from the channel catalogue, with range checks."""

from __future__ import annotations

import pandas as pd
import pandera.pandas as pa

from thermid.data_schema.channels import Channel, Table, get_table
from thermid.errors import SchemaError

_PANDERA_DTYPES = {
    "float64": "float64",
    "int64": "int64",
    "string": None,  # pandas 2 object / pandas 3 str: checked element-wise below
    "category": "category",
    "bool": "bool",
    "date": "object",
    "timestamp[ns, UTC]": pd.DatetimeTZDtype("ns", "UTC"),
}


def _column(channel: Channel) -> pa.Column:
    checks = []
    if channel.valid_min is not None or channel.valid_max is not None:
        lo = channel.valid_min if channel.valid_min is not None else -float("inf")
        hi = channel.valid_max if channel.valid_max is not None else float("inf")
        checks.append(pa.Check.in_range(lo, hi, error=f"outside [{lo}, {hi}] {channel.unit}"))
    if channel.dtype == "string":
        checks.append(pa.Check(lambda v: isinstance(v, str), element_wise=True,
                               error="not a string"))
    return pa.Column(
        _PANDERA_DTYPES[channel.dtype],
        checks=checks,
        nullable=channel.nullable,
        coerce=channel.dtype not in ("string", "category"),
        description=f"{channel.description} [{channel.unit}]",
        title=channel.name,
    )


def pandera_schema(table: Table | str) -> pa.DataFrameSchema:
    """pandera ``DataFrameSchema`` of a declared table (dtypes, nullability, ranges)."""
    t = get_table(table) if isinstance(table, str) else table
    return pa.DataFrameSchema(
        {c.name: _column(c) for c in t.channels},
        strict=t.strict,
        ordered=False,
        name=t.name,
    )


def validate(df: pd.DataFrame, table: Table | str, *, where: str = "") -> pd.DataFrame:
    """Validate ``df`` against a declared table.

    Parameters
    ----------
    df : table to check
    table : declared table or its name
    where : what the table is (a file or day), put in front of the error message

    Returns
    -------
    DataFrame
        ``df`` with dtypes coerced to the declared ones.

    Raises
    ------
    SchemaError
        Naming every failing column with its unit, the problem and up to three bad values.
    """
    t = get_table(table) if isinstance(table, str) else table
    try:
        return pandera_schema(t).validate(df, lazy=True)
    except pa.errors.SchemaErrors as exc:
        fc = exc.failure_cases
        lines = []
        for (col, check), grp in fc.groupby(["column", "check"], dropna=False, sort=True):
            unit = t[col].unit if isinstance(col, str) and col in t else ""
            vals = ", ".join(repr(v) for v in grp["failure_case"].head(3).tolist())
            idx = grp["index"].head(3).tolist() if "index" in grp else []
            lines.append(f"column {col!r} [{unit}]: {check} (values {vals}; rows {idx}; "
                         f"{len(grp)} failing)")
        prefix = f"{where}: " if where else ""
        raise SchemaError(f"{prefix}table {t.name!r} fails its schema: " + "; ".join(lines)) from None
