import pytest


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    """The three FMUs, built once per test session into a temporary folder."""
    from fmus.build import build_fmus
    return build_fmus(tmp_path_factory.mktemp("fmus"))
