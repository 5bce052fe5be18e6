"""The C library loader shared by training (``mallopt``) and sweep workers (``prctl``)."""

from __future__ import annotations

import platform
import sys

import pytest

from mrpp_bench.core.libc import c_library


@pytest.mark.skipif(
    sys.platform != "linux" or platform.libc_ver()[0] != "glibc", reason="glibc only"
)
def test_c_library_is_loaded_once_with_the_calls_we_use():
    libc = c_library()
    assert libc is not None
    assert c_library() is libc  # cached: find_library runs ldconfig
    assert callable(libc.mallopt) and callable(libc.prctl)
