"""Packaging the Python FMUs apart from the co-simulation: their hermetic bundle of the project's code and their native loader (``loader.c``)."""
