"""The scenario: the frozen schema and override syntax, loading TOML into a checked ``Scenario``, shaped FMUs, SSP/OSP in and out; the built-in scenarios in ``builtin/``."""
