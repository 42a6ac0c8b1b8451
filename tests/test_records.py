"""The one atomic writer: whole files or none, the mode of a plain open, no temporary left."""

import json
import os
import stat

import pytest

from swashlab.design.records import (
    atomic_path,
    save_figure_atomic,
    write_bytes_atomic,
    write_json_atomic,
    write_text_atomic,
)
from swashlab.models import atomic


def test_records_and_models_share_one_writer():
    assert write_text_atomic is atomic.write_text_atomic and atomic_path is atomic.atomic_path


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "table.csv"
    target.write_bytes(b"previous")

    def half(handle):
        handle.write(b"half a table")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        write_bytes_atomic(target, half)
    assert target.read_bytes() == b"previous"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["table.csv"]


def test_text_and_json_are_written_whole_with_the_umask_mode(tmp_path):
    umask = os.umask(0o022)
    try:
        write_text_atomic(tmp_path / "deep" / "a.md", "µ-text\n")
        write_json_atomic(tmp_path / "b.json", {"x": float("inf"), "y": [1.5]})
    finally:
        os.umask(umask)
    assert (tmp_path / "deep" / "a.md").read_bytes() == "µ-text\n".encode()
    assert json.loads((tmp_path / "b.json").read_text()) == {"x": "inf", "y": [1.5]}
    assert stat.S_IMODE((tmp_path / "b.json").stat().st_mode) == 0o644
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.json", "deep"]


def test_a_figure_keeps_the_format_of_its_name(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot([0, 1], [1, 0])
    path = save_figure_atomic(fig, tmp_path / "bode.svg")
    assert path.read_text(encoding="utf-8").lstrip().startswith("<?xml")
    assert not plt.get_fignums() and [p.name for p in tmp_path.iterdir()] == ["bode.svg"]
