"""The main job's outputs pinned by digest: moving code must not change a byte.

The lockstep ``summary.json`` and ``timeseries.npz`` of the default scenario (the spiral,
β = 1) and of the raster at β = 5 are hashed. A change that alters these numbers on purpose
updates the digests in the same commit and says so in its message.

Last changed on purpose by the tracking-over-the-links work: the Jetson sends the position
fix first and the STM32 ticks 5 ms after the sensor instant (the fix of t_k is used at tick
k), a DVL node sends measured velocities over CAN (BSC's u, r, w), the IMU sends its yaw
rate, and the DEPTH frame's LSB is 0.1 mm (was 1 mm): every tracking number moves.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from hil_bridge.cli import main

DIGESTS = {
    "spiral": {
        "summary.json": "e1cbdb1ac450f79b01b69dfa01b3984e1ca61c020e3d1fca74e982c74da512f7",
        "timeseries.npz": "bd0c997de673ed17f1f4da6e5e87fac034489f3df2d90392e47d9e8b32941032",
    },
    "raster": {
        "summary.json": "a0cddf7f4773905b8db691d00a83ac286b6f5801c8aff4c0b3d6bc75dabedbb2",
        "timeseries.npz": "8ff0f797fa42641cda6eb91301e50e59e49f2a252ec7fbdfc299bc1a8d273179",
    },
}


@pytest.mark.parametrize("name", sorted(DIGESTS))
def test_lockstep_outputs_unchanged(name: str, tmp_path: Path) -> None:
    out = tmp_path / name
    argv = ["run", name, "--out", str(out), "--quiet"]
    argv += ["--set", "output.figures=false", "--set", "output.mcap=false"]
    assert main(argv) == 0
    for filename, digest in DIGESTS[name].items():
        got = hashlib.sha256((out / filename).read_bytes()).hexdigest()
        assert got == digest, f"{name}/{filename} changed"
