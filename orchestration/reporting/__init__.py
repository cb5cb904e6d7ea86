"""What a person reads from a run: figures (``plots``) and their ``style``, ``report.md``, and the provenance of a run (``scenario.toml``, ``run.json``, ``--version``)."""
