"""Shared fixtures.

``built_fmus`` builds the six FMUs once per test session (into a session temporary
directory) and returns ``{model identifier: path of the .fmu}``; tests that use it are FMU
tests and should carry the ``fmu`` marker.
"""

import pytest


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory):
    """Build all FMUs once per session; ``{name: pathlib.Path}``."""
    from orchestration.build import build_fmus

    return build_fmus(tmp_path_factory.mktemp("fmus"))
