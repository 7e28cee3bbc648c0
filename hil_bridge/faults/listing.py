"""The catalogue as text, JSON and Markdown (``tasr-fil faults --list``, docs/faults.md).

Everything here is derived from :data:`~hil_bridge.faults.catalogue.CATALOGUE`: docs/faults.md
is ``tasr-fil faults --list --markdown``, and a test checks that the file is that output.
"""

from __future__ import annotations

import json
from typing import Any

from hil_bridge.faults.catalogue import ALIASES, CATALOGUE
from hil_bridge.faults.model import Entry, FaultParam

# MAVLink common FAILURE_UNIT / FAILURE_TYPE names (the values the catalogue declares)
UNIT_NAMES = {0: "SENSOR_GYRO", 2: "SENSOR_MAG", 3: "SENSOR_BARO", 4: "SENSOR_GPS",
              101: "SYSTEM_MOTOR", 102: "SYSTEM_SERVO", 105: "SYSTEM_MAVLINK_SIGNAL"}  # fmt: skip
TYPE_NAMES = {0: "OK", 1: "OFF", 2: "STUCK", 3: "GARBAGE", 4: "WRONG", 5: "SLOW", 6: "DELAYED",
              7: "INTERMITTENT"}  # fmt: skip


def _default(p: FaultParam) -> str:
    if p.default is None:
        return "(required)"
    if isinstance(p.default, tuple):
        shown = [f"0x{v:X}" if p.name == "ids" else f"{v:g}" for v in p.default]
        return "[" + ", ".join(shown) + "]"
    if isinstance(p.default, float):
        return f"{p.default:g}"
    return repr(p.default) if isinstance(p.default, str) else str(p.default)


def param_text(p: FaultParam) -> str:
    """``name = default`` with its unit and what is allowed."""
    unit = f" {p.unit}" if p.unit and p.kind is not str else ""
    return f"{p.name} = {_default(p)}{unit} ({p.allowed()}): {p.description}"


def mavlink_text(e: Entry) -> str:
    """``FAILURE_UNIT_x / FAILURE_TYPE_y`` or ''."""
    if e.mavlink is None:
        return ""
    unit, ftype = e.mavlink
    return f"FAILURE_UNIT_{UNIT_NAMES[unit]} / FAILURE_TYPE_{TYPE_NAMES[ftype]}"


def entry_dict(e: Entry) -> dict[str, Any]:
    """One entry as JSON (``tasr-fil faults --list --json``)."""
    r = e.reaction
    return {
        "name": e.name,
        "target": e.target,
        "kind": e.kind,
        "summary": e.summary,
        "params": [
            {
                "name": p.name,
                "type": {float: "float", int: "int", str: "str", tuple: "list", bool: "bool"}[
                    p.kind
                ],
                "default": list(p.default) if isinstance(p.default, tuple) else p.default,
                "unit": p.unit,
                "minimum": p.minimum,
                "maximum": p.maximum,
                "choices": list(p.choices),
                "description": p.description,
            }
            for p in e.params
        ],
        "modes": list(e.modes),
        "duration": e.duration,
        "requires": {k: v for k, v in e.requires},
        "mavlink": None if e.mavlink is None else {"unit": e.mavlink[0], "type": e.mavlink[1]},
        "px4": e.px4,
        "reaction": {
            "state": r.state,
            "checks": list(r.checks),
            "subjects": list(r.subjects),
            "within_s": r.within_s,
            "effect": r.effect,
            "text": r.text(),
        },
        "alias": next((k for k, v in ALIASES.items() if v == e.name), None),
    }


def catalogue_json() -> str:
    """The catalogue as a JSON array (one object per entry)."""
    return json.dumps([entry_dict(e) for e in CATALOGUE], indent=2, ensure_ascii=False) + "\n"


def catalogue_text() -> str:
    """The catalogue, one block per entry (``tasr-fil faults --list``)."""
    lines = []
    for e in CATALOGUE:
        modes = " and ".join(e.modes)
        extra = [modes]
        if e.requires:
            extra.append(", ".join(f"{k} = {v!r}" for k, v in e.requires))
        if e.mavlink:
            extra.append(mavlink_text(e))
        lines.append(f"{e.name}  ({'; '.join(extra)})")
        lines.append(f"    {e.summary}")
        for p in e.params:
            lines.append(f"    {param_text(p)}")
        lines.append(f"    reaction: {e.reaction.text()}")
    return "\n".join(lines) + "\n"


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def catalogue_markdown() -> str:
    """docs/faults.md: how faults are scheduled and applied, then the catalogue."""
    out = [_MARKDOWN_HEAD.strip(), ""]
    out.append(f"## The catalogue ({len(CATALOGUE)} entries)")
    out.append("")
    out.append("| target:kind | what | parameters | modes | MAV_CMD_INJECT_FAILURE | reaction |")
    out.append("|---|---|---|---|---|---|")
    for e in CATALOGUE:
        params = "<br>".join(_cell(param_text(p)) for p in e.params) or "—"
        modes = ", ".join(e.modes)
        if e.requires:
            modes += "<br>" + ", ".join(f"{k} = {v!r}" for k, v in e.requires)
        if e.duration == "forbidden":
            modes += "<br>an event (no duration_s)"
        mav = mavlink_text(e).replace(" / ", "<br>") or "—"
        out.append(
            f"| `{e.name}` | {_cell(e.summary)} | {params} | {modes} | {mav} | "
            f"{_cell(e.reaction.text())} |"
        )
    out.append("")
    out.append("## The first fault keys")
    out.append("")
    out.append(
        "The `faults.*` keys of the first fault options are kept as aliases of catalogue "
        "entries (lockstep only, as before):"
    )
    out.append("")
    for key, name in ALIASES.items():
        out.append(f"- `{key}` → `{name}`")
    out.append("")
    return "\n".join(out)


_MARKDOWN_HEAD = """
# Fault injection

Generated by `tasr-fil faults --list --markdown` from the catalogue
(`hil_bridge/faults/catalogue.py`); a test checks that this file is that output.

Faults act on the emulator's side only: as wrappers around the world's ports, sensors,
clock and plant (`hil_bridge/faults/hooks.py`), as extra nodes and bus faults on the
emulated CAN bus, and as node events of the lockstep run (a Jetson crash or restart, a
fresh firmware on the same HAL after a brown-out or a watchdog reset). The firmware sees a
fault only through its inputs.

## Scheduling faults

In a scenario, an array of tables, validated like every other key (an unknown target,
kind or parameter, or a value out of range, is refused with the table and the key named):

```toml
[[fault]]
target = "imu.yaw"      # the entries below
kind = "stuck"
start_s = 30.0
duration_s = 5.0        # omitted: to the end of the run
# the kind's parameters, e.g. offset = 1.0
```

On the command line, `--fault TARGET:KIND@START[+DURATION][,key=value...]` (values are
TOML values), repeatable, appended to the scenario's tables:

```sh
tasr-fil run spiral --fault imu.yaw:stuck@30+5 --fault "can.babbler:babble@10,id=0"
```

A fault is a pure schedule: the i-th one draws its randomness from
`numpy.random.default_rng([seed, 16 + i])`, so a run repeats bit for bit and adding a
fault shifts no other random process. Each entry names the modes it works in: the
world-side faults (sensors, actuators, environment, the Jetson's UART and clock) work in
real time too; the others need the lockstep run's virtual time and are refused in real
time with the key named.

## Live injection from a ground station

With `gcs.url` set, MAV_CMD_INJECT_FAILURE (param1 failure unit, param2 failure type,
param3 instance, 0 = all) through the ground-station endpoint applies the entry with that
unit and type at once, until a FAILURE_TYPE_OK for the same unit; the endpoint answers
COMMAND_ACK as PX4's failure-injection module does: ACCEPTED, UNSUPPORTED for what the
catalogue lacks (or a fault the mode cannot apply live), DENIED for an entry the rig
cannot have (a jet with ideal actuators). For jets and servos the instance picks the
index. From MAVProxy: `long INJECT_FAILURE 4 1 0` (the position fix off); from a script:
`conn.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_INJECT_FAILURE, 0, 4, 1, 0, 0,
0, 0, 0)`.

## What a run reports

`summary.json` → `faults`: one record per injected fault with `target`, `kind`, `origin`
(`fault[i]`, a `faults.*` key, `gcs`), `start_s`, `end_s`, `params`, `detected`,
`detected_by` (the firmware's first detection naming the fault's subject, from its start to
0.5 s after its end), `detect_latency_s`, `state_after` (the most severe firmware state over
that span: TRACKING < ARMED < DEGRADED < BOOT < FAILSAFE), `expected` (the reaction below)
and `as_expected`.

`tasr-fil faults SCENARIO --out DIR [--only PATTERN]` runs every entry (or those whose
`target:kind` matches the glob) on the scenario, one lockstep run each, on every core, and
writes `matrix.json`, `matrix.md` and `matrix.png`: per entry, detected or not, by which
check, the latency, the state after, the worst position error, whether tracking recovered
and whether the reaction is the documented one; exit 1 when one is not.

The reaction column: the state the firmware is left in and the check that detects the
fault (with the subject it names, and the latency bound where the fault compromises
tracking), or what error an undetectable fault causes.
"""


__all__ = ["catalogue_json", "catalogue_markdown", "catalogue_text", "entry_dict", "param_text"]
