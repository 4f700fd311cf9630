"""The IK tests run on both IK paths: the compiled kernel (when numba imports) and the numpy reference."""
from __future__ import annotations

import pytest

from puppet.kinematics import backend

_BOTH = ("test_kin_ik.py", "test_kin_ik_batch.py", "test_kin_ik_locked.py", "test_kin_mimic.py")


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    if metafunc.definition.path.name in _BOTH and "ik_path" in metafunc.fixturenames:
        paths = ["numpy", "numba"] if backend.available() else ["numpy"]
        metafunc.parametrize("ik_path", paths, indirect=True)


@pytest.fixture(autouse=True)
def ik_path(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch):
    """The IK path of the test (``PUPPET_IK_BACKEND``); tests outside ``_BOTH`` keep the default."""
    path = getattr(request, "param", None)
    if path is not None:
        monkeypatch.setenv(backend.ENV_VAR, path)
    backend.reread_environment()
    yield path
    backend.reread_environment()
