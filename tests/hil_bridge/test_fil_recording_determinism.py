"""Lockstep FIL runs repeat exactly: same scenario and seed → the same recording, bit for bit."""

from __future__ import annotations

from pathlib import Path

import pytest

from hil_bridge import config
from hil_bridge.modes import lockstep
from hil_bridge.recording import read_messages

# seeded processes on every path: sensor noise, UART jitter, CAN frame drops
NOISY = (
    "sensors.position_noise_m=0.002",
    "link.uart.jitter_us=40",
    "faults.can_drop_probability=0.01",
)
FILES = ("run.mcap", "run.tlog", "run.log")


def record(out: Path, *overrides: str) -> lockstep.LockstepResult:
    """A short lockstep run of the spiral written into ``out``."""
    scn = config.load("spiral").with_overrides(("duration_s=3", *overrides))
    out.mkdir(parents=True, exist_ok=True)
    return lockstep.run(scn, None, out)


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("determinism")
    out = {}
    for name, seed in (("a", 7), ("b", 7), ("other", 8)):
        record(root / name, *NOISY, f"seed={seed}")
        out[name] = root / name
    return out


def test_same_seed_same_messages(runs: dict[str, Path]) -> None:
    a = list(read_messages(runs["a"] / "run.mcap"))
    b = list(read_messages(runs["b"] / "run.mcap"))
    assert len(a) == len(b) > 5 * 150  # 150 ticks, ≥ 5 messages each
    for n, (ma, mb) in enumerate(zip(a, b, strict=True)):
        assert ma == mb, f"message {n} differs: {ma[:2]} vs {mb[:2]}"
    topics = {t for t, _, _ in a}
    assert {"/tick", "/timing", "/stm32/io", "/can/frames", "/uart/jetson_to_stm32"} <= topics


@pytest.mark.parametrize("name", FILES)
def test_same_seed_byte_identical_files(runs: dict[str, Path], name: str) -> None:
    a = (runs["a"] / name).read_bytes()
    b = (runs["b"] / name).read_bytes()
    assert len(a) > 1000
    assert a == b
    assert (runs["a"] / name).read_bytes() == (runs["b"] / name).read_bytes()


def test_seeded_processes_are_on(runs: dict[str, Path]) -> None:
    # the drop fault must have acted, or the run would not exercise the bus's generator
    dropped = sum(
        "drop" in f["faults"]
        for _, _, m in read_messages(runs["a"] / "run.mcap", ["/can/frames"])
        for f in m["frames"]
    )
    assert dropped > 0


def test_other_seed_differs(runs: dict[str, Path]) -> None:
    a = list(read_messages(runs["a"] / "run.mcap", ["/tick"]))
    c = list(read_messages(runs["other"] / "run.mcap", ["/tick"]))
    assert len(a) == len(c)
    assert a[0][1] == c[0][1]  # same tick times …
    differing = [n for n, (x, y) in enumerate(zip(a, c, strict=True)) if x[2] != y[2]]
    assert len(differing) > len(a) // 2  # … but other noise: other firmware inputs and truth
    for name in FILES:
        assert (runs["a"] / name).read_bytes() != (runs["other"] / name).read_bytes(), name
