"""Declared tables, channels, Arrow/pandera schemas and the test-day manifest model."""

from thermid.data_schema.arrow import arrow_schema, units_of
from thermid.data_schema.channels import (
    CABIN_POSITIONS,
    CANONICAL_CHANNELS,
    CHANNELS,
    DAY_MANIFEST,
    FLOWBENCH,
    FUSED_DAY,
    RAW_SIGNALS,
    SCHEMA_VERSION,
    TABLES,
    Channel,
    Table,
    get_table,
)
from thermid.data_schema.manifest import TestDayManifest, load_manifest
from thermid.data_schema.validation import pandera_schema, validate

__all__ = [
    "CABIN_POSITIONS",
    "CANONICAL_CHANNELS",
    "CHANNELS",
    "DAY_MANIFEST",
    "FLOWBENCH",
    "FUSED_DAY",
    "RAW_SIGNALS",
    "SCHEMA_VERSION",
    "TABLES",
    "Channel",
    "Table",
    "TestDayManifest",
    "arrow_schema",
    "get_table",
    "load_manifest",
    "pandera_schema",
    "units_of",
    "validate",
]
