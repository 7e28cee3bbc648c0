"""Golden vectors of the fixed-point control law, for unit-testing a C implementation.

A vector set is a directory with two files:

``vectors.csv``
    One row per control tick, integers only. The header names each column and its
    format as ``group.field:Qm.f`` (``tick:int``, ``t_us:us``, ``sat.NAME:count``).
    Groups: ``meas`` and ``ref`` are the tick's inputs (:class:`MeasurementQ`,
    :class:`ReferenceQ`); ``out`` the outputs of :func:`control_step_q`
    (:class:`ControlOutputQ`, τ after the actuator bound first); ``next`` the observer
    and TD state after the tick (after :func:`observer_step_q` with the saturated τ:
    ideal actuators); ``sat`` the sticky saturation counters after the tick.
``manifest.json``
    The format version, the SHA-256 of the CSV, every column with its Q format and unit,
    the integer constants of the law (``params_q``, exactly what the C build embeds; and
    ``constants``: each one's equation, real value, raw int32 and fraction bits), the
    float parameters they came from, the counter names and the scenario.

A C test starts from the zero state (``started = false``, all fields 0), feeds each row's
``meas`` and ``ref`` to its tick and compares every ``out``, ``next`` and ``sat`` column
bit for bit; :func:`replay` does exactly that with the Python core.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from firmware_py.errors import VectorFormatError
from firmware_py.reference.params import ControllerKind, ControllerParams
from firmware_py.stm32.binding import TickTrace, constants_table, params_q
from firmware_py.stm32.control_q import (
    ControlOutputQ,
    ControlStateQ,
    LawParamsQ,
    Lin,
    MeasurementQ,
    ReferenceQ,
    tick_q,
)
from firmware_py.stm32.leso_q import LesoParamsQ
from firmware_py.stm32.qformats import (
    ANGLE_FRAC,
    DOT_FRAC,
    FORCE_FRAC,
    MOMENT_FRAC,
    POS_FRAC,
    SAT_NAMES,
    VEL_FRAC,
    qname,
)
from firmware_py.stm32.td_q import TdParamsQ

FORMAT_NAME = "tasr-fil fixed-point golden vectors"
FORMAT_VERSION = 1
CSV_NAME = "vectors.csv"
MANIFEST_NAME = "manifest.json"


@dataclass(frozen=True, slots=True)
class Column:
    """One CSV column: ``group.field`` and its format (fraction bits, or a plain integer)."""

    name: str
    frac: int | None  # None: a plain integer (tick, µs, count)
    unit: str
    kind: str = "Q"  # "Q", "int", "us" or "count"

    @property
    def q(self) -> str:
        """Format label used in the CSV header."""
        return qname(self.frac) if self.frac is not None else self.kind

    @property
    def header(self) -> str:
        """The CSV header cell ``name:format``."""
        return f"{self.name}:{self.q}"


P, A, V, D = POS_FRAC, ANGLE_FRAC, VEL_FRAC, DOT_FRAC
_Field = tuple[str, int, str]  # (field, fraction bits, unit)
_MEAS: tuple[_Field, ...] = (
    ("x", P, "m"),
    ("y", P, "m"),
    ("z", P, "m"),
    ("yaw", A, "rad"),
    ("u", V, "m/s"),
    ("r", V, "rad/s"),
    ("w", V, "m/s"),
)
_REF: tuple[_Field, ...] = (
    ("x", P, "m"),
    ("y", P, "m"),
    ("z", P, "m"),
    ("theta", A, "rad"),
    ("u", V, "m/s"),
    ("r", V, "rad/s"),
    ("w", V, "m/s"),
    ("u_dot", D, "m/s²"),
    ("r_dot", D, "rad/s²"),
    ("w_dot", D, "m/s²"),
)
_OUT: tuple[_Field, ...] = (
    ("tau_u", FORCE_FRAC, "N"),
    ("tau_w", FORCE_FRAC, "N"),
    ("tau_r", MOMENT_FRAC, "N·m"),
    ("tau_u_cmd", FORCE_FRAC, "N"),
    ("tau_w_cmd", FORCE_FRAC, "N"),
    ("tau_r_cmd", MOMENT_FRAC, "N·m"),
    ("x_e", P, "m"),
    ("y_e", P, "m"),
    ("z_e", P, "m"),
    ("theta_e", A, "rad"),
    ("x_bar", P, "m"),
    ("u_d", V, "m/s"),
    ("r_d", V, "rad/s"),
    ("w_d", V, "m/s"),
    ("u_d_dot", D, "m/s²"),
    ("r_d_dot", D, "rad/s²"),
    ("w_d_dot", D, "m/s²"),
    ("td_u_v1", V, "m/s"),
    ("td_r_v1", V, "rad/s"),
    ("z1u", P, "m (modular)"),
    ("z2u", V, "m/s"),
    ("z3u", D, "m/s²"),
    ("z1r", A, "rad"),
    ("z2r", V, "rad/s"),
    ("z3r", D, "rad/s²"),
    ("z1w", P, "m"),
    ("z2w", V, "m/s"),
    ("z3w", D, "m/s²"),
    ("theta", A, "rad"),
    ("s", P, "m (modular)"),
)
_NEXT: tuple[_Field, ...] = (
    ("leso_u.z1", P, "m (modular)"),
    ("leso_u.z2", V, "m/s"),
    ("leso_u.z3", D, "m/s²"),
    ("leso_r.z1", A, "rad"),
    ("leso_r.z2", V, "rad/s"),
    ("leso_r.z3", D, "rad/s²"),
    ("leso_w.z1", P, "m"),
    ("leso_w.z2", V, "m/s"),
    ("leso_w.z3", D, "m/s²"),
    ("td_u.v1", V, "m/s"),
    ("td_u.v2", D, "m/s²"),
    ("td_r.v1", V, "rad/s"),
    ("td_r.v2", D, "rad/s²"),
)

COLUMNS: tuple[Column, ...] = (
    Column("tick", None, "", "int"),
    Column("t_us", None, "µs", "us"),
    *(Column(f"meas.{n}", f, u) for n, f, u in _MEAS),
    *(Column(f"ref.{n}", f, u) for n, f, u in _REF),
    *(Column(f"out.{n}", f, u) for n, f, u in _OUT),
    *(Column(f"next.{n}", f, u) for n, f, u in _NEXT),
    *(Column(f"sat.{n}", None, "", "count") for n in SAT_NAMES),
)
HEADER: tuple[str, ...] = tuple(c.header for c in COLUMNS)
N_INPUT = 2 + len(_MEAS) + len(_REF)  # tick, t_us, meas.*, ref.*: the columns a test feeds


def _next_values(s: ControlStateQ) -> tuple[int, ...]:
    lu, lr, lw = s.leso_u, s.leso_r, s.leso_w
    return (
        *(lu.z1, lu.z2, lu.z3, lr.z1, lr.z2, lr.z3, lw.z1, lw.z2, lw.z3),
        *(s.td_u.v1, s.td_u.v2, s.td_r.v1, s.td_r.v2),
    )


def _out_values(o: ControlOutputQ) -> tuple[int, ...]:
    return tuple(getattr(o, n) for n, _, _ in _OUT)


def row_of(tick: int, tr: TickTrace) -> list[int]:
    """The CSV row of one traced tick."""
    m, r = tr.meas, tr.ref
    return [
        tick,
        m.t_us,
        *(getattr(m, n) for n, _, _ in _MEAS),
        *(getattr(r, n) for n, _, _ in _REF),
        *_out_values(tr.out),
        *_next_values(tr.state),
        *tr.state.sat,
    ]


def inputs_of(row: Sequence[int]) -> tuple[MeasurementQ, ReferenceQ]:
    """The tick's integer inputs from a CSV row."""
    t_us = row[1]
    i = 2
    mv = row[i : i + len(_MEAS)]
    i += len(_MEAS)
    rv = row[i : i + len(_REF)]
    meas = MeasurementQ(t_us, mv[0], mv[1], mv[2], mv[3], mv[4], mv[5], mv[6])
    ref = ReferenceQ(t_us, *rv)
    return meas, ref


# --------------------------------------------------------------------------------------
# Parameters ↔ JSON
# --------------------------------------------------------------------------------------


def params_to_json(p: LawParamsQ) -> dict[str, Any]:
    """The integer constants as plain JSON (nested objects; Lin as {"g", "c"})."""

    def conv(v: Any) -> Any:
        if isinstance(v, ControllerKind):
            return v.value
        if dataclasses.is_dataclass(v) and not isinstance(v, type):
            return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, tuple):
            return [conv(x) for x in v]
        return v

    out: dict[str, Any] = conv(p)
    return out


def _int(d: dict[str, Any], key: str, where: str) -> int:
    v = d.get(key)
    if type(v) is not int:
        raise VectorFormatError(f"{where}.{key} = {v!r} is not allowed: expected an integer")
    return v


def _record(cls: type[Any], d: Any, where: str) -> Any:
    if not isinstance(d, dict):
        raise VectorFormatError(f"{where} = {d!r} is not allowed: expected an object")
    names = [f.name for f in dataclasses.fields(cls)]
    extra = sorted(set(d) - set(names))
    if extra:
        raise VectorFormatError(f"{where}: unknown keys {extra}; allowed: {names}")
    values: dict[str, Any] = {}
    for n in names:
        v = d.get(n)
        if type(v) is bool:
            values[n] = v
        elif isinstance(v, list):  # a table (the LESO's gap constants)
            for i, item in enumerate(v):
                if type(item) is not int:
                    raise VectorFormatError(
                        f"{where}.{n}[{i}] = {item!r} is not allowed: expected an integer"
                    )
            values[n] = tuple(v)
        else:
            values[n] = _int(d, n, where)
    return cls(**values)


def params_from_json(d: Any) -> LawParamsQ:
    """Rebuild :class:`LawParamsQ` from :func:`params_to_json` output (validated)."""
    if not isinstance(d, dict):
        raise VectorFormatError(f"params_q = {d!r} is not allowed: expected an object")
    names = [f.name for f in dataclasses.fields(LawParamsQ)]
    if set(d) != set(names):
        raise VectorFormatError(f"params_q keys {sorted(d)} are not allowed: expected {names}")
    try:
        kind = ControllerKind(d["kind"])
    except ValueError:
        allowed = [k.value for k in ControllerKind]
        raise VectorFormatError(
            f"params_q.kind = {d['kind']!r}: expected one of {allowed}"
        ) from None
    values: dict[str, Any] = {"kind": kind}
    for f in dataclasses.fields(LawParamsQ):
        n = f.name
        v = d[n]
        where = f"params_q.{n}"
        if n == "kind":
            continue
        if n.startswith("leso_"):
            values[n] = _record(LesoParamsQ, v, where)
        elif n.startswith("td_"):
            values[n] = _record(TdParamsQ, v, where)
        elif n.endswith("_max"):
            values[n] = _int(d, n, "params_q")
        else:
            if not isinstance(v, dict) or set(v) != {"g", "c"}:
                raise VectorFormatError(f"{where} = {v!r}: expected {{'g': int, 'c': [int, ...]}}")
            c = v["c"]
            if not isinstance(c, list) or any(type(x) is not int for x in c):
                raise VectorFormatError(f"{where}.c = {c!r}: expected a list of integers")
            values[n] = Lin(_int(v, "g", where), tuple(c))
    return LawParamsQ(**values)


# --------------------------------------------------------------------------------------
# Writing, reading, replaying
# --------------------------------------------------------------------------------------


def _csv_bytes(traces: Sequence[TickTrace]) -> bytes:
    buf = io.StringIO(newline="")
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(HEADER)
    for k, tr in enumerate(traces):
        w.writerow(row_of(k, tr))
    return buf.getvalue().encode("utf-8")


def write_vectors(
    out_dir: Path,
    traces: Sequence[TickTrace],
    params: ControllerParams,
    scenario: dict[str, Any] | None = None,
) -> tuple[Path, Path]:
    """Write ``vectors.csv`` and ``manifest.json`` for traced ticks; return both paths.

    ``traces`` must start at the firmware's first tick (zero state).
    """
    if not traces:
        raise VectorFormatError("no ticks to export: expected at least one traced tick")
    if traces[0].out.t_us != traces[0].meas.t_us:
        raise VectorFormatError("trace is inconsistent: output and input times differ")
    out_dir.mkdir(parents=True, exist_ok=True)
    data = _csv_bytes(traces)
    csv_path = out_dir / CSV_NAME
    csv_path.write_bytes(data)
    pq = params_q(params)
    manifest = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "csv": CSV_NAME,
        "sha256": hashlib.sha256(data).hexdigest(),
        "rows": len(traces),
        "controller": params.kind.value,
        "initial_state": "ControlStateQ(): started = false, every field and counter 0",
        "actuators": "ideal: the applied τ of each tick is out.tau_u, out.tau_w, out.tau_r",
        "columns": [
            {"name": c.name, "format": c.q, "frac": c.frac, "unit": c.unit} for c in COLUMNS
        ],
        "inputs": list(HEADER[:N_INPUT]),
        "sat_counters": list(SAT_NAMES),
        "params_q": params_to_json(pq),
        "constants": [
            {
                "equation": e.equation,
                "term": e.term,
                "value": float(e.value),
                "raw": e.raw,
                "frac": e.frac,
            }
            for e in constants_table(params)
        ],
        "params": _float_params(params),
        "scenario": scenario or {},
    }
    man_path = out_dir / MANIFEST_NAME
    man_path.write_text(json.dumps(manifest, indent=2, ensure_ascii=False) + "\n", "utf-8")
    return csv_path, man_path


def _float_params(p: ControllerParams) -> dict[str, Any]:
    d = dataclasses.asdict(p)
    d["kind"] = p.kind.value
    return d


@dataclass(frozen=True)
class GoldenVectors:
    """A loaded vector set: manifest, integer constants and rows."""

    manifest: dict[str, Any]
    params_q: LawParamsQ
    rows: list[list[int]]


def load_vectors(directory: Path) -> GoldenVectors:
    """Read a vector set, checking its format, header and SHA-256."""
    man_path = directory / MANIFEST_NAME
    try:
        manifest = json.loads(man_path.read_text("utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise VectorFormatError(f"{man_path}: cannot read the manifest ({exc})") from exc
    if manifest.get("format") != FORMAT_NAME or manifest.get("version") != FORMAT_VERSION:
        raise VectorFormatError(
            f"{man_path}: format {manifest.get('format')!r} v{manifest.get('version')!r} "
            f"is not allowed: expected {FORMAT_NAME!r} v{FORMAT_VERSION}"
        )
    csv_path = directory / str(manifest.get("csv", CSV_NAME))
    data = csv_path.read_bytes()
    digest = hashlib.sha256(data).hexdigest()
    if digest != manifest.get("sha256"):
        raise VectorFormatError(
            f"{csv_path}: SHA-256 {digest} does not match the manifest's {manifest.get('sha256')}"
        )
    reader = csv.reader(io.StringIO(data.decode("utf-8"), newline=""))
    header = next(reader, None)
    if header is None or tuple(header) != HEADER:
        raise VectorFormatError(f"{csv_path}: header does not match format v{FORMAT_VERSION}")
    rows = []
    for line_no, cells in enumerate(reader, start=2):
        if len(cells) != len(HEADER):
            raise VectorFormatError(
                f"{csv_path}:{line_no}: {len(cells)} cells, expected {len(HEADER)}"
            )
        try:
            rows.append([int(c) for c in cells])
        except ValueError as exc:
            raise VectorFormatError(f"{csv_path}:{line_no}: not an integer ({exc})") from None
    if len(rows) != manifest.get("rows"):
        raise VectorFormatError(
            f"{csv_path}: {len(rows)} rows, manifest says {manifest.get('rows')}"
        )
    return GoldenVectors(manifest, params_from_json(manifest.get("params_q")), rows)


@dataclass(frozen=True, slots=True)
class Mismatch:
    """One output that differs from the vectors."""

    tick: int
    column: str
    expected: int
    got: int


def replay(gv: GoldenVectors, limit: int = 100) -> list[Mismatch]:
    """Feed every row's inputs to :func:`tick_q` from the zero state; list the differences.

    Stops collecting after ``limit`` mismatches. An empty list means bit-for-bit equal.
    """
    p = gv.params_q
    state = ControlStateQ()
    bad: list[Mismatch] = []
    for row in gv.rows:
        meas, ref = inputs_of(row)
        state, out = tick_q(p, state, meas, ref)
        got = (*_out_values(out), *_next_values(state), *state.sat)
        for j, (e, g) in enumerate(zip(row[N_INPUT:], got, strict=True)):
            if e != g:
                bad.append(Mismatch(row[0], HEADER[N_INPUT + j], e, g))
                if len(bad) >= limit:
                    return bad
    return bad
