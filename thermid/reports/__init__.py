"""Figures, tables and the self-contained HTML validation report (reads results only)."""
