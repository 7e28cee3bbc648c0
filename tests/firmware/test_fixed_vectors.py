"""Golden vectors: export, manifest, bit-for-bit replay, tamper detection."""

from __future__ import annotations

import csv
import hashlib
import json
from pathlib import Path

import pytest

from firmware_py.errors import VectorFormatError
from firmware_py.reference.params import ControllerKind, ControllerParams
from firmware_py.stm32.binding import params_q
from firmware_py.stm32.qformats import FORCE_FRAC, MOMENT_FRAC, N_SAT
from firmware_py.stm32.vectors import (
    CSV_NAME,
    HEADER,
    MANIFEST_NAME,
    load_vectors,
    params_from_json,
    params_to_json,
    replay,
)
from hil_bridge import config
from hil_bridge.cli import main
from hil_bridge.modes import inprocess

SETS = ["--set", "beta=5", "--set", "duration_s=6"]


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("vectors")
    assert main(["vectors", "raster", *SETS, "--out", str(out)]) == 0
    return out


def test_files_header_and_manifest(exported: Path) -> None:
    man = json.loads((exported / MANIFEST_NAME).read_text())
    data = (exported / CSV_NAME).read_bytes()
    assert man["sha256"] == hashlib.sha256(data).hexdigest()
    assert man["rows"] == 300
    assert man["controller"] == "tds-leso-bsc"
    header = data.decode().splitlines()[0].split(",")
    assert tuple(header) == HEADER
    assert "meas.x:Q8.23" in header and "ref.theta:Q9.22" in header
    assert "out.tau_r:Q3.28" in header and "next.td_u.v2:Q10.21" in header
    assert sum(h.startswith("sat.") for h in header) == N_SAT
    assert {c["name"] for c in man["columns"]} == {h.split(":")[0] for h in header}
    assert man["sat_counters"][0] == "INPUT"
    assert any(c["term"] == "k6/b" and c["equation"] == "Eq. 46a tau_u" for c in man["constants"])


def test_replay_is_bit_for_bit(exported: Path) -> None:
    assert replay(load_vectors(exported)) == []


def test_vectors_are_the_runner_s_run(exported: Path) -> None:
    # the exported ticks are the closed-loop runner's ticks: same τ, tick for tick
    scn = config.load("raster").with_overrides(
        ["beta=5", "duration_s=6", "firmware=fixed", "output.figures=false"]
    )
    series = inprocess.run(scn).series
    gv = load_vectors(exported)
    i_u, i_r = HEADER.index("out.tau_u:Q8.23"), HEADER.index("out.tau_r:Q3.28")
    assert [row[i_u] / (1 << FORCE_FRAC) for row in gv.rows] == list(series.col("tau_u"))
    assert [row[i_r] / (1 << MOMENT_FRAC) for row in gv.rows] == list(series.col("tau_r"))


def _rewrite(directory: Path, tick: int, column: str, delta: int, fix_sha: bool) -> None:
    path = directory / CSV_NAME
    rows = list(csv.reader(path.read_text().splitlines()))
    j = rows[0].index(column)
    rows[tick + 1][j] = str(int(rows[tick + 1][j]) + delta)
    text = "\n".join(",".join(r) for r in rows) + "\n"
    path.write_text(text)
    if fix_sha:
        man_path = directory / MANIFEST_NAME
        man = json.loads(man_path.read_text())
        man["sha256"] = hashlib.sha256(text.encode()).hexdigest()
        man_path.write_text(json.dumps(man))


def test_a_changed_output_is_reported_where_it_is(exported: Path, tmp_path: Path) -> None:
    for name in (CSV_NAME, MANIFEST_NAME):
        (tmp_path / name).write_bytes((exported / name).read_bytes())
    _rewrite(tmp_path, 123, "out.tau_w:Q8.23", 1, fix_sha=True)
    bad = replay(load_vectors(tmp_path))
    assert [(m.tick, m.column, m.got - m.expected) for m in bad] == [(123, "out.tau_w:Q8.23", -1)]


def test_a_changed_file_fails_the_checksum(exported: Path, tmp_path: Path) -> None:
    for name in (CSV_NAME, MANIFEST_NAME):
        (tmp_path / name).write_bytes((exported / name).read_bytes())
    _rewrite(tmp_path, 5, "meas.x:Q8.23", 1, fix_sha=False)
    with pytest.raises(VectorFormatError, match="SHA-256"):
        load_vectors(tmp_path)


@pytest.mark.parametrize("kind", list(ControllerKind), ids=lambda k: k.value)
def test_params_round_trip_through_json(kind: ControllerKind) -> None:
    pq = params_q(ControllerParams(kind=kind))
    assert params_from_json(json.loads(json.dumps(params_to_json(pq)))) == pq


def test_bad_params_are_refused_with_the_key() -> None:
    d = params_to_json(params_q())
    d["tau_u"]["c"][0] = 1.5
    with pytest.raises(VectorFormatError, match="tau_u"):
        params_from_json(d)
    d = params_to_json(params_q())
    d["leso_u"]["extra"] = 1
    with pytest.raises(VectorFormatError, match="extra"):
        params_from_json(d)


def test_bsc_vectors_replay(tmp_path: Path) -> None:
    assert (
        main(["vectors", "spiral", "--set", "controller=bsc", *SETS, "--out", str(tmp_path)]) == 0
    )
    gv = load_vectors(tmp_path)
    assert gv.manifest["controller"] == "bsc"
    assert replay(gv) == []
