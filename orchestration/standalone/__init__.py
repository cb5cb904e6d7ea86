"""Standalone FMUs: the models as C, compiled into shared libraries that need only the C library."""
