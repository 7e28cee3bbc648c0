"""The recorder's MCAP writer writes, byte for byte, what mcap's own ``Writer`` writes."""

from __future__ import annotations

import io
import random

import pytest
from mcap.writer import CompressionType, Writer

from hil_bridge.recording.mcap_writer import ChunkedWriter

MCAP_COMPRESSION = {"zstd": CompressionType.ZSTD, "none": CompressionType.NONE}


def _calls(seed: int) -> list[tuple[str, tuple[object, ...]]]:
    """A random session: schemas and channels (some registered late), metadata, messages
    of every size on every channel, log times out of order now and then."""
    rng = random.Random(seed)
    calls: list[tuple[str, tuple[object, ...]]] = [("start", ("", "tasr-fil"))]
    calls.append(("add_metadata", ("scenario", {"json": "{}", "source": "spiral"})))
    channels = 0
    for s in range(3):
        calls.append(("register_schema", (f"s{s}", "jsonschema", b'{"type":"object"}' * s)))
    for _ in range(4):
        channels += 1
        calls.append(("register_channel", (f"/t{channels}", "json", 1 + channels % 3, {})))
    t = 0
    for n in range(600):
        if n in (150, 380):
            channels += 1
            calls.append(("register_channel", (f"/late{channels}", "json", 2, {"k": "v"})))
        if n == 240:
            calls.append(("add_metadata", ("later", {"a": "b"})))
        t += rng.randrange(0, 3_000_000)
        log_t = max(0, t - rng.randrange(0, 50_000_000)) if rng.random() < 0.1 else t
        data = rng.randbytes(rng.choice((0, 5, 200, 3000, 20_000)))
        ch = rng.randrange(1, channels + 1)
        calls.append(("add_message", (ch, log_t, data, log_t, n)))
    calls.append(("finish", ()))
    return calls


def _replay(writer: object, calls: list[tuple[str, tuple[object, ...]]]) -> None:
    for name, args in calls:
        if name == "add_message":
            ch, log_t, data, pub, seq = args
            writer.add_message(  # type: ignore[attr-defined]
                channel_id=ch, log_time=log_t, data=data, publish_time=pub, sequence=seq
            )
        elif name == "start":
            writer.start(profile=args[0], library=args[1])  # type: ignore[attr-defined]
        else:
            getattr(writer, name)(*args)


@pytest.mark.parametrize("compression", sorted(MCAP_COMPRESSION))
@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("chunk_size", [1, 4096, 64 * 1024])
def test_same_bytes_as_mcap_writer(compression: str, seed: int, chunk_size: int) -> None:
    calls = _calls(seed)
    theirs, ours = io.BytesIO(), io.BytesIO()
    _replay(Writer(theirs, chunk_size=chunk_size, compression=MCAP_COMPRESSION[compression]), calls)
    _replay(ChunkedWriter(ours, chunk_size, compression), calls)
    assert ours.getvalue() == theirs.getvalue()


def test_no_message_at_all() -> None:
    calls: list[tuple[str, tuple[object, ...]]] = [
        ("start", ("", "x")),
        ("register_schema", ("s", "jsonschema", b"{}")),
        ("register_channel", ("/a", "json", 1, {})),
        ("finish", ()),
    ]
    theirs, ours = io.BytesIO(), io.BytesIO()
    _replay(Writer(theirs, chunk_size=1024), calls)
    _replay(ChunkedWriter(ours, 1024), calls)
    assert ours.getvalue() == theirs.getvalue()
