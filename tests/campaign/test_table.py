"""The results table: whole files only, one row per config hash, a lock per folder."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pyarrow.dataset as ds
import pytest

from hil_bridge.campaign import table
from hil_bridge.errors import CampaignError


def _row(n: int, status: str = "ok", **more: object) -> dict[str, object]:
    return {"row": n, "config_hash": f"h{n}", "status": status, "rms.z": 0.1 * n, **more}


def test_rows_are_written_in_batches_and_read_back(tmp_path: Path) -> None:
    t = table.ResultsTable(tmp_path)
    for n in range(3):
        t.append(_row(n))
    t.flush()
    t.append(_row(3, extra="only here"))
    t.flush()
    rows = table.read(tmp_path)
    assert [r["row"] for r in rows] == [0, 1, 2, 3]
    assert rows[0]["extra"] is None and rows[3]["extra"] == "only here"
    # a plain Parquet dataset for any reader
    assert ds.dataset(tmp_path / table.RESULTS).count_rows() == 4


def test_a_batch_is_due_after_its_interval(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(table, "FLUSH_INTERVAL_S", 0.0)
    t = table.ResultsTable(tmp_path)
    t.append(_row(0))
    assert t.written == 1 and len(table.read(tmp_path)) == 1


def test_one_row_per_hash_and_a_lost_row_gives_way(tmp_path: Path) -> None:
    t = table.ResultsTable(tmp_path)
    t.append(_row(0, "lost", error="KilledWorker: ..."))
    t.append(_row(1))
    t.flush()
    t.append(_row(0))
    t.append(_row(1))  # a repeat of a row already there
    t.flush()
    rows = table.read(tmp_path)
    assert [(r["row"], r["status"]) for r in rows] == [(0, "ok"), (1, "ok")]


def test_compact_merges_the_parts(tmp_path: Path) -> None:
    t = table.ResultsTable(tmp_path)
    for n in range(4):
        t.append(_row(n))
        t.flush()
    assert len(list((tmp_path / table.RESULTS).glob("part-*.parquet"))) == 4
    t.compact()
    parts = list((tmp_path / table.RESULTS).glob("part-*.parquet"))
    assert [p.name for p in parts] == ["part-000005.parquet"]
    assert [r["row"] for r in table.read(tmp_path)] == [0, 1, 2, 3]
    table.ResultsTable(tmp_path, fresh=True)
    assert table.read(tmp_path) == []


def test_compact_from_memory_gives_the_table_a_read_back_gives(tmp_path: Path) -> None:
    earlier = table.ResultsTable(tmp_path)  # a session that stopped: its parts stay
    earlier.append(_row(0, "lost", error="KilledWorker: ..."))
    earlier.append(_row(1, odd=1.5))
    earlier.flush()
    t = table.ResultsTable(tmp_path)  # the session that completes
    t.append(_row(0))
    t.flush()
    t.append(_row(2, odd="text"))
    t.append(_row(1))  # a repeat of a row of the earlier session: the first one is kept
    t.flush()
    expected = table.to_arrow(table.read(tmp_path)).to_pylist()  # a merge of the files
    t.compact()
    assert len(list((tmp_path / table.RESULTS).glob("part-*.parquet"))) == 1
    assert table.read(tmp_path) == expected
    assert [(r["row"], r["status"], r["odd"]) for r in expected] == [
        (0, "ok", None), (1, "ok", "1.5"), (2, "ok", '"text"'),
    ]  # fmt: skip
    # a part this table did not write (nor find) is merged from the file
    t.append(_row(3))
    t.flush()
    (tmp_path / table.RESULTS / "part-000009.parquet").write_bytes(
        next((tmp_path / table.RESULTS).glob("part-000004.parquet")).read_bytes()
    )
    t.compact()
    assert [r["row"] for r in table.read(tmp_path)] == [0, 1, 2, 3]


def test_a_half_written_file_is_not_read(tmp_path: Path) -> None:
    t = table.ResultsTable(tmp_path)
    t.append(_row(0))
    t.flush()
    (tmp_path / table.RESULTS / ".part-000002.parquet.tmp").write_bytes(b"PAR1 cut short")
    assert len(table.read(tmp_path)) == 1
    assert table.ResultsTable(tmp_path)._next == 2


def test_mixed_kinds_in_one_column_become_text(tmp_path: Path) -> None:
    t = table.ResultsTable(tmp_path)
    t.append(_row(0, odd=1.5))
    t.append(_row(1, odd="text"))
    t.flush()
    assert [r["odd"] for r in table.read(tmp_path)] == ["1.5", '"text"']


def test_a_folder_in_use_is_refused(tmp_path: Path) -> None:
    with table.locked(tmp_path):
        assert (tmp_path / table.LOCK).read_text().strip() == str(os.getpid())
        other = subprocess.run(
            [sys.executable, "-c", "from pathlib import Path; from hil_bridge.campaign import "
             f"table\nwith table.locked(Path({str(tmp_path)!r})): pass"],
            check=False, capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        assert other.returncode != 0 and "is in use by another campaign" in other.stderr
    assert not (tmp_path / table.LOCK).exists()
    (tmp_path / table.LOCK).write_text("999999999\n")  # left by a process that is gone
    with table.locked(tmp_path):
        pass


def test_an_unreadable_part_is_named(tmp_path: Path) -> None:
    (tmp_path / table.RESULTS).mkdir()
    (tmp_path / table.RESULTS / "part-000001.parquet").write_bytes(b"not parquet")
    with pytest.raises(CampaignError, match=r"part-000001\.parquet: not a readable Parquet file"):
        table.read(tmp_path)
