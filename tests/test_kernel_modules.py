"""Kernel modules load where numba does; without it, None after one warning per process."""

import sys
import warnings

import pytest

from tex4d_core import kernel_modules


@pytest.fixture
def fresh_numba_check():
    kernel_modules._numba_loads.cache_clear()
    yield
    kernel_modules._numba_loads.cache_clear()


def test_a_kernel_module_loads_where_numba_does(fresh_numba_check):
    module = kernel_modules.kernel_module("views.depth_image_kernel")
    assert module is not None and hasattr(module, "grey_depth_levels")


def test_without_numba_every_kernel_is_none_after_one_warning(fresh_numba_check, monkeypatch):
    monkeypatch.setitem(sys.modules, "numba", None)  # `import numba` now fails
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert kernel_modules.kernel_module("views.depth_image_kernel") is None
        assert kernel_modules.kernel_module("uv.layout_kernel") is None
    assert len(caught) == 1 and "pip install numba" in str(caught[0].message)
