"""Every catalogue entry, injected into a short lockstep spiral, gets its documented reaction.

Parametrized over the registry itself: an entry is tested the day it is declared. Each run
is 3 s of simulated time with the fault at t = 1 s for the entry's test window; the record
in summary.json's ``faults`` (from the firmware's detections and states) must match the
entry's reaction: the state, the detecting check, and the latency bound where the fault
compromises tracking. The catalogue's structure is checked against pymavlink's enums and
the other tables it must agree with.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from hil_bridge import config
from hil_bridge.cli import main
from hil_bridge.config import Config
from hil_bridge.errors import RunAborted
from hil_bridge.faults import catalogue
from hil_bridge.faults.catalogue import CATALOGUE, TRACKING_LATENCY_S
from hil_bridge.faults.listing import TYPE_NAMES, UNIT_NAMES, catalogue_markdown
from hil_bridge.faults.model import Entry
from hil_bridge.faults.runtime import injector_class
from hil_bridge.modes import lockstep

ROOT = Path(__file__).resolve().parents[2]
START_S = 1.0  # [s] the fault's start in every entry's run
# Documented reactions the firmware does not give yet, by entry: the test is a strict
# expected failure (the day the firmware gives it, the entry must leave this table).
RUN = ["duration_s=3", "output.mcap=false", "output.figures=false"]


@pytest.fixture(scope="module")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A fault-free 2 s run's run.tlog and run.log, for the replay faults."""
    out = tmp_path_factory.mktemp("baseline")
    cfg = config.load("spiral").with_overrides(["duration_s=2", "output.figures=false"])
    lockstep.run(cfg, None, out)
    return {"tlog": out / "run.tlog", "log": out / "run.log"}


def entry_config(entry: Entry, recordings: dict[str, Path]) -> Config:
    """The 3 s spiral with ``entry`` at t = 1 s for its test window (its rig, its file)."""
    cfg = config.load("spiral").with_overrides([*RUN, *(f"{k}={v}" for k, v in entry.requires)])
    table: dict[str, object] = {"target": entry.target, "kind": entry.kind, "start_s": START_S}
    if entry.duration != "forbidden" and entry.test_duration_s is not None:
        table["duration_s"] = entry.test_duration_s
    if any(p.name == "file" for p in entry.params):
        table["file"] = str(recordings["tlog" if entry.target.startswith("uart") else "log"])
    return config.replace_values(cfg, fault=[table])


@pytest.mark.parametrize("entry", CATALOGUE, ids=lambda e: e.name)
def test_each_entry_gets_its_documented_reaction(entry: Entry, recordings: dict[str, Path]) -> None:
    cfg = entry_config(entry, recordings)
    if injector_class(entry).__name__ == "RunAbort":
        stop_s = START_S + cfg.link.stm32_phase_us * 1e-6  # the first firmware tick after it
        with pytest.raises(RunAborted, match=re.escape(f"t = {stop_s:.3f} s (fault[0])")):
            lockstep.run(cfg)
        return
    res = lockstep.run(cfg)  # no entry may crash the run
    (rec,) = res.run.summary.faults
    reaction = entry.reaction
    assert (rec.target, rec.kind, rec.start_s) == (entry.target, entry.kind, START_S)
    assert rec.expected == reaction.text()
    assert rec.state_after == reaction.state, rec
    assert rec.detected == bool(reaction.checks) or (reaction.optional and not rec.detected), rec
    if rec.detected:
        assert rec.detected_by in reaction.checks, rec
        assert rec.detect_latency_s is not None and rec.detect_latency_s >= 0.0
        if reaction.within_s is not None:
            assert rec.detect_latency_s <= reaction.within_s, rec
    assert rec.as_expected, rec


def test_the_catalogue_has_at_least_30_distinct_entries() -> None:
    names = [e.name for e in CATALOGUE]
    assert len(names) >= 30
    assert len(set(names)) == len(names)
    assert set(catalogue.BY_NAME) == set(names)


def test_the_catalogue_covers_the_issue_list() -> None:
    have = set(catalogue.BY_NAME)
    for sensor in ("fix", "imu.yaw", "depth"):
        for kind in ("off", "stuck", "noise", "bias", "drift", "jump", "slow", "delayed",
                     "intermittent", "nan"):  # fmt: skip
            assert f"{sensor}:{kind}" in have
    for name in ("act.jet:off", "act.jet:weak", "act.servo:stuck", "act.node:off",
                 "uart.jetson:off", "uart.jetson:loss", "uart.jetson:bit_errors",
                 "uart.jetson:burst", "uart.jetson:replay", "can.bus:drop", "can.bus:corrupt",
                 "can.imu:bus_off", "can.babbler:babble", "can.bus:load", "can.yaw:spoof",
                 "can.pwm:spoof", "can.bus:replay", "jetson:crash", "jetson:restart",
                 "jetson:clock_offset", "jetson:clock_drift", "stm32:brownout",
                 "stm32:overrun", "env.disturbance:impulse", "env.current:step",
                 "plant.gain:drop", "plant.drag:add"):  # fmt: skip
        assert name in have, name


def test_every_fault_that_compromises_tracking_has_the_latency_bound() -> None:
    compromising = [
        e for e in CATALOGUE
        if e.kind in ("stuck", "jump", "nan", "spoof") and e.target in ("fix", "imu.yaw", "depth",
                                                                         "can.yaw", "can.pwm")
    ] + [catalogue.BY_NAME["act.node:off"]]  # fmt: skip
    for e in compromising:
        assert e.reaction.checks, e.name
        assert e.reaction.within_s == TRACKING_LATENCY_S, e.name


def test_every_entry_resolves_and_its_defaults_are_allowed() -> None:
    for e in CATALOGUE:
        cls = injector_class(e)
        assert cls.side in ("world", "lockstep"), e.name
        # a world-side fault works in real time; a lockstep one must say it does not
        assert ("realtime" in e.modes) == (cls.side == "world" and e.target != "sim.run"), e.name
        for p in e.params:
            if p.default is not None:
                assert p.check(p.default) == p.default, (e.name, p.name)
        assert e.reaction.state in ("TRACKING", "DEGRADED", "FAILSAFE", "BOOT"), e.name
        # a detectable fault names its check, an undetectable one the error it causes
        assert e.reaction.checks or e.reaction.effect, e.name
        assert not e.reaction.optional or (e.reaction.checks and e.reaction.effect), e.name


def test_the_mavlink_units_and_types_are_pymavlinks() -> None:
    for value, name in UNIT_NAMES.items():
        assert getattr(mavlink2, f"FAILURE_UNIT_{name}") == value
    for value, name in TYPE_NAMES.items():
        assert getattr(mavlink2, f"FAILURE_TYPE_{name}") == value
    pairs = [e.mavlink for e in CATALOGUE if e.mavlink is not None]
    assert len(pairs) == len(set(pairs))  # one entry per (unit, type)
    assert all(unit in UNIT_NAMES and t in TYPE_NAMES for unit, t in pairs)
    for e in CATALOGUE:
        if e.mavlink is not None:  # live injection applies world-side faults only
            assert injector_class(e).side == "world", e.name


def test_list_json_lists_every_entry(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["faults", "--list", "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert len(listed) >= 30
    assert [d["name"] for d in listed] == [e.name for e in CATALOGUE]
    yaw_stuck = next(d for d in listed if d["name"] == "imu.yaw:stuck")
    assert yaw_stuck["reaction"]["checks"] and yaw_stuck["modes"] == ["lockstep", "realtime"]
    drop = next(d for d in listed if d["name"] == "can.bus:drop")
    assert drop["alias"] == "faults.can_drop_probability"
    assert {p["name"] for p in drop["params"]} == {"probability", "ids"}


def test_list_prints_every_entry_with_its_reaction(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["faults", "--list"]) == 0
    text = capsys.readouterr().out
    for e in CATALOGUE:
        assert f"{e.name}  (" in text
        assert e.reaction.text() in text


def test_docs_faults_md_is_the_generated_catalogue() -> None:
    doc = (ROOT / "docs" / "faults.md").read_text(encoding="utf-8")
    assert doc == catalogue_markdown(), "run `tasr-fil faults --list --markdown > docs/faults.md`"
