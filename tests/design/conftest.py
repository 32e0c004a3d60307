import pytest


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path_factory, monkeypatch):
    """Keep the FE/MMR curve cache of the tests out of the user's cache folder."""
    monkeypatch.setenv("NANOPOS_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "nanopos-cache"))
