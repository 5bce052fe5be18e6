from __future__ import annotations

import os
import stat

import pytest

from mrpp_bench.core.files import atomic_output, current_umask


def test_atomic_output_replaces_on_success_and_keeps_the_old_file_on_failure(tmp_path):
    target = tmp_path / "sub" / "results.parquet"
    with atomic_output(target) as tmp:
        tmp.write_text("first")
    assert target.read_text() == "first"
    with pytest.raises(RuntimeError), atomic_output(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("crash while writing")
    assert target.read_text() == "first"
    assert sorted(p.name for p in target.parent.iterdir()) == ["results.parquet"]


def test_output_files_get_the_mode_the_umask_gives(tmp_path):
    old = os.umask(0o022)
    try:
        for umask, mode in ((0o022, 0o644), (0o002, 0o664), (0o077, 0o600)):
            os.umask(umask)
            assert current_umask() == umask
            target = tmp_path / f"results-{umask:o}.parquet"
            with atomic_output(target) as tmp:
                tmp.write_text("rows")
            assert stat.S_IMODE(target.stat().st_mode) == mode, oct(umask)
    finally:
        os.umask(old)
    assert current_umask() == old
