"""The main job's outputs pinned by digest: moving code must not change a byte.

The lockstep ``summary.json`` and ``timeseries.npz`` of the default scenario (the spiral,
β = 1) and of the raster at β = 5 are hashed. A change that alters these numbers on purpose
updates the digests in the same commit and says so in its message.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from hil_bridge.cli import main

DIGESTS = {
    "spiral": {
        "summary.json": "03e54aa1a4a7792b303b03f1e33cf705611b6880017aff6df158593a9a585c4b",
        "timeseries.npz": "b50084ebd093f6e7b622b509f32e7ce68951ced477fe033c83bd32ba6e078c5d",
    },
    "raster": {
        "summary.json": "73c61a14035a4893dccd32b4086e214403553f812ca0300cafacbdad940e37c7",
        "timeseries.npz": "a3dcd8c9459a302d05d64f44d01d557ab496cf9988d33c1342bfa027f3449aea",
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
