"""The main job's outputs pinned by digest: moving code must not change a byte.

The lockstep ``summary.json`` and ``timeseries.npz`` of the default scenario (the spiral,
β = 1) and of the raster at β = 5 are hashed. A change that alters these numbers on purpose
updates the digests in the same commit and says so in its message.

Last changed on purpose by the fault-injection and link-security work: summary.json gains
the `faults` records and the `clock`, `realtime` and `fault` parameters, the authenticated
PWM frame (PWM_AUTH) adds CAN load, every Jetson message and both heartbeats are signed
(UART bytes), the bxCAN receive path adds node counters, and a run lets its last tick's
frames finish whether or not it records. The time series (every tracking number) did not
change.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from hil_bridge.cli import main

DIGESTS = {
    "spiral": {
        "summary.json": "3ec173b3f09062267072c9e2df7b38bcd3758b72970d51318be713716edfada6",
        "timeseries.npz": "b50084ebd093f6e7b622b509f32e7ce68951ced477fe033c83bd32ba6e078c5d",
    },
    "raster": {
        "summary.json": "b85cbb66853db3cc09ea0e1f6b6941ca4aa955c53e267216f93db7f287c6f701",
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
