"""The outputs: results and their CSV/JSON export, figures and their style, the report, provenance."""
