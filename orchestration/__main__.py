"""``python -m orchestration`` and the ``adcosim`` command: the CLI (:func:`orchestration.cli.main`),
with a Ctrl-C during its start-up (its imports, before its own handlers are installed) reported
in one line, exit 130, instead of a traceback."""

import sys


def main(argv=None) -> int:
    """Entry point of the ``adcosim`` command; returns the exit code."""
    try:
        from .cli import main as cli_main

        return cli_main(argv)
    except KeyboardInterrupt:
        print("adcosim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
