"""Arrow schemas generated from the channel catalogue, units in the field metadata."""

from __future__ import annotations

import pyarrow as pa

from thermid.data_schema.channels import SCHEMA_VERSION, Channel, Table, get_table

_ARROW_TYPES = {
    "float64": pa.float64(),
    "int64": pa.int64(),
    "string": pa.string(),
    "category": pa.dictionary(pa.int32(), pa.string()),
    "bool": pa.bool_(),
    "date": pa.date32(),
    "timestamp[ns, UTC]": pa.timestamp("ns", tz="UTC"),
}


def arrow_field(channel: Channel) -> pa.Field:
    """Arrow field of one channel, with ``unit``, ``description`` and ``source`` metadata."""
    meta = {
        b"unit": channel.unit.encode(),
        b"description": channel.description.encode(),
        b"source": channel.source.encode(),
    }
    if channel.valid_min is not None:
        meta[b"valid_min"] = repr(float(channel.valid_min)).encode()
    if channel.valid_max is not None:
        meta[b"valid_max"] = repr(float(channel.valid_max)).encode()
    return pa.field(channel.name, _ARROW_TYPES[channel.dtype], nullable=channel.nullable,
                    metadata=meta)


def arrow_schema(table: Table | str) -> pa.Schema:
    """Arrow schema of a declared table.

    The schema metadata holds ``thermid_table`` and ``thermid_schema_version`` and
    nothing time-dependent, so written files are byte-for-byte reproducible.
    """
    t = get_table(table) if isinstance(table, str) else table
    return pa.schema(
        [arrow_field(c) for c in t.channels],
        metadata={
            b"thermid_table": t.name.encode(),
            b"thermid_schema_version": str(SCHEMA_VERSION).encode(),
        },
    )


def units_of(schema: pa.Schema) -> dict[str, str]:
    """Column name -> unit read back from an Arrow schema's field metadata."""
    out = {}
    for f in schema:
        meta = f.metadata or {}
        out[f.name] = meta.get(b"unit", b"").decode()
    return out
