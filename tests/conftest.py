"""Fixtures shared by the kernel tests."""

import pytest

from policies.primitives import kernels as K

BACKENDS = ["numpy", pytest.param("numba", marks=pytest.mark.skipif(
    not K._load_numba(), reason="numba is not installed"))]
"""Parameters for ``@pytest.mark.parametrize("backend", BACKENDS, indirect=True)``."""


@pytest.fixture
def backend(request):
    """Run the test with the kernels' backend ``request.param``, restored afterwards."""
    saved = K._requested
    K.set_backend(request.param)
    yield request.param
    K._requested = saved
