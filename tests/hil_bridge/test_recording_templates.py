"""The recording's JSON templates write, byte for byte, what json writes of the dicts."""

from __future__ import annotations

import math
import random
from pathlib import Path

import pytest

from hil_bridge.ports.can_faults import BusFrame
from hil_bridge.ports.taps import TickIo
from hil_bridge.ports.uart_emulated import UartChunk
from hil_bridge.recording import templates
from hil_bridge.recording.foxglove_messages import frame_transform
from hil_bridge.recording.logs import CandumpWriter
from hil_bridge.recording.messages import (
    can_decoded_record,
    can_frame_message,
    frames_of_tick,
    tick_message,
    timing_message,
    uart_chunk_message,
)
from hil_bridge.recording.recorder import MESSAGE_JSON
from protocols.can_codec import DecodedCanFrame, load_database

RNG_SEEDS = range(20)


def _floats(rng: random.Random, n: int) -> list[float]:
    out = []
    for _ in range(n):
        kind = rng.random()
        if kind < 0.1:
            out.append(0.0)
        elif kind < 0.15:
            out.append(-0.0)
        elif kind < 0.3:
            out.append(rng.uniform(-1e-9, 1e-9))
        elif kind < 0.4:
            out.append(rng.uniform(-1e12, 1e12))
        else:
            out.append(rng.uniform(-10, 10))
    return out


@pytest.mark.parametrize("seed", RNG_SEEDS)
def test_tick(seed: int) -> None:
    rng = random.Random(seed)
    names = templates.FIRMWARE_NAMES
    fw = dict(zip(names, [rng.randrange(10**9), *_floats(rng, len(names) - 1)], strict=True))
    for firmware in (fw, {}):
        for ages in (None, [rng.choice([None, rng.randrange(10**6)]) for _ in range(4)]):
            for pwm in (None, [rng.randrange(3000) for _ in range(18)]):
                truth, ref = _floats(rng, 7), _floats(rng, 7)
                errors, tau = _floats(rng, 4), _floats(rng, 3)
                t_s = rng.randrange(10**7) * 1e-6
                want = MESSAGE_JSON.encode(
                    tick_message(
                        t_s, "TRACKING", truth=truth, reference=ref, errors=errors,
                        firmware=firmware, tau_acting=tau, ages_us=ages, pwm_us=pwm,
                    )
                )  # fmt: skip
                got = templates.tick(
                    t_s, "TRACKING", truth=truth, reference=ref, errors=errors,
                    firmware=tuple(firmware.values()) if firmware else None,
                    tau_acting=tau, ages_us=ages, pwm_us=pwm,
                )  # fmt: skip
                assert got == want


def test_tick_leaves_what_it_cannot_write_to_json() -> None:
    truth = [0.0] * 7
    base = {"truth": truth, "reference": truth, "errors": [0.0] * 4, "firmware": None,
            "tau_acting": [0.0] * 3, "ages_us": None, "pwm_us": None}  # fmt: skip
    assert templates.tick(0.0, "BOOT", **base) is not None  # type: ignore[arg-type]
    for bad in (1, math.nan, math.inf, True, None):
        values = dict(base, truth=[bad, *truth[1:]])
        assert templates.tick(0.0, "BOOT", **values) is None  # type: ignore[arg-type]


@pytest.mark.parametrize("seed", RNG_SEEDS)
def test_frame_transform(seed: int) -> None:
    rng = random.Random(seed)
    x, y, z, theta = _floats(rng, 4)
    t_ns = rng.randrange(10**12)
    want = MESSAGE_JSON.encode(frame_transform(t_ns, "truth", (x, y, z), theta))
    assert templates.frame_transform(t_ns, "truth", (x, y, z), theta) == want
    assert templates.frame_transform(t_ns, "truth", (1, y, z), theta) is None


def test_timing() -> None:
    for late in (None, 1965, -3):
        values = (150, 157, 74, 230, 1555, 20000, late)
        want = MESSAGE_JSON.encode(
            timing_message(
                values[0], uart_jetson_to_stm32_bytes=values[1],
                uart_stm32_to_jetson_bytes=values[2], uart_budget_bytes=values[3],
                can_bits=values[4], can_budget_bits=values[5], pwm_arrival_after_tick_us=late,
            )
        )  # fmt: skip
        assert templates.timing(*values) == want
    assert templates.timing(1, 2, 3, 4, 5, 6, True) is None


@pytest.mark.parametrize("seed", RNG_SEEDS)
def test_uart_chunk_and_can_frames(seed: int) -> None:
    rng = random.Random(seed)
    chunk = UartChunk(rng.randrange(10**8), rng.randbytes(rng.randrange(300)), rng.randrange(5),
                      rng.randrange(10**11), rng.randrange(10**11))  # fmt: skip
    want = MESSAGE_JSON.encode(uart_chunk_message(chunk, "jetson_to_stm32"))
    assert templates.uart_chunk(chunk, "jetson_to_stm32") == want
    frames = [
        BusFrame(rng.randrange(10**11), rng.randrange(10**11), rng.choice(["stm32", "imu"]),
                 rng.randrange(0x800), rng.randbytes(rng.randrange(9)), rng.randrange(200),
                 tuple(rng.choice(["drop", "corrupt", "delay"]) for _ in range(rng.randrange(3))))
        for _ in range(rng.randrange(12))
    ]  # fmt: skip
    want = MESSAGE_JSON.encode(frames_of_tick(seed, [can_frame_message(f) for f in frames]))
    assert templates.can_frames(seed, frames) == want


@pytest.mark.parametrize("seed", RNG_SEEDS)
def test_io(seed: int) -> None:
    rng = random.Random(seed)
    io = TickIo(
        rng.randrange(10**8), bytearray(rng.randbytes(rng.randrange(200))),
        bytearray(rng.randbytes(rng.randrange(100))),
        [(rng.randrange(10**8), rng.randrange(0x800), rng.randbytes(8)) for _ in range(5)],
        [(rng.randrange(0x800), rng.randbytes(rng.randrange(9)), rng.random() < 0.5)
         for _ in range(rng.randrange(9))],
        [rng.randrange(3000) for _ in range(18)],
    )  # fmt: skip
    assert templates.io_message(io) == MESSAGE_JSON.encode(io.to_json())


@pytest.mark.parametrize("seed", RNG_SEEDS)
def test_can_decoded(seed: int) -> None:
    rng = random.Random(seed)
    for layout in load_database().messages:
        raw = {s.name: rng.randint(s.raw_min, s.raw_max) for s in layout.signals}
        d = DecodedCanFrame(rng.randrange(10**8), layout.name, layout.frame_id, 3, raw, 0)
        for node in ("act", "stm32"):
            want = MESSAGE_JSON.encode(can_decoded_record(node, d))
            assert templates.can_decoded_item(node, d) == want
            assert templates.can_decoded_item(node, d) == want  # from the cache


def test_candump_frames(tmp_path: Path) -> None:
    rng = random.Random(3)
    frames = [(rng.randrange(10**9), rng.randrange(0x800), rng.randbytes(rng.randrange(9)))
              for _ in range(200)] + [(5, 0x1ABCDEF, b"\x01")]  # fmt: skip
    one, many = CandumpWriter(tmp_path / "one.log"), CandumpWriter(tmp_path / "many.log")
    for f in frames:
        one.write(*f)
    many.write_frames(frames)
    one.close()
    many.close()
    assert (tmp_path / "many.log").read_bytes() == (tmp_path / "one.log").read_bytes()
    assert many.lines == one.lines == len(frames)
