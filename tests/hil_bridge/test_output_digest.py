"""The main job's outputs pinned by digest: moving code must not change a byte.

Every file a run writes is hashed, except ``run_info.json`` (its wall time and real-time
factor are the machine's, kept out of the summary for that reason) and the figures (PNG,
turned off here: their bytes depend on the matplotlib build, not on the run). Pinned:

- the lockstep spiral (β = 1, the main job), recording on: ``summary.json``,
  ``timeseries.npz``, the MCAP recording, the tlog and the candump log;
- the same run with the recording off (``output.mcap=false``): no recording file is
  written, and the summary differs from the recorded one by the ``output.mcap`` parameter
  alone;
- the lockstep raster at β = 5, recording on;
- short lockstep runs (20 s, recording on) with the full actuator chain, and with faults
  on every link and a firmware reset (a UART with bit errors, CAN corruption and drops, a
  spoofed yaw frame, a brown-out), so the receive-error, E2E and reset paths are pinned
  too;
- the in-process spiral, with ideal actuators and with the full chain.

A change that alters these bytes on purpose updates the digests in the same commit and
says so in its message.

Last changed on purpose by the tracking-over-the-links work: the Jetson sends the position
fix first and the STM32 ticks 5 ms after the sensor instant (the fix of t_k is used at tick
k), a DVL node sends measured velocities over CAN (BSC's u, r, w), the IMU sends its yaw
rate, the DEPTH frame's LSB is 0.1 mm (was 1 mm), and full-chain runs in every mode carry
the allocation section: every tracking number moves. The recording files, the
recording-off run, the short runs and the in-process runs are pinned too, so that the
faster hot path is checked byte for byte against them.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from hil_bridge.cli import main

SHORT = ("--set", "duration_s=20")  # [s] of simulated time for the short runs
FAULTS = (
    "--fault", "uart.jetson:bit_errors@4+2", "--fault", "can.bus:corrupt@7+2",
    "--fault", "can.yaw:spoof@10+1", "--fault", "stm32:brownout@13",
    "--fault", "can.bus:drop@16+1",
)  # fmt: skip

# case: (scenario, extra arguments, {file: sha256})
CASES: dict[str, tuple[str, tuple[str, ...], dict[str, str]]] = {
    "spiral": (
        "spiral",
        (),
        {
            "summary.json": "93d20ef5c480bc8f9869493ed6176337306b463a710b5129b651379b303e38cc",
            "timeseries.npz": "bd0c997de673ed17f1f4da6e5e87fac034489f3df2d90392e47d9e8b32941032",
            "run.mcap": "dc100605f8ad623acd582c2aac3fb5c6f17d4c58888f7f741938b5fa7fdd8358",
            "run.tlog": "e343344bb531d869d064b98521aecc70874b2d8b84758e37925c0abade18fe19",
            "run.log": "cae14a438616fc0398f9328e1901bb650df4939fa6f5d8f67982e2eba84545db",
        },
    ),
    "spiral-unrecorded": (
        "spiral",
        ("--set", "output.mcap=false"),
        {
            "summary.json": "e1cbdb1ac450f79b01b69dfa01b3984e1ca61c020e3d1fca74e982c74da512f7",
            "timeseries.npz": "bd0c997de673ed17f1f4da6e5e87fac034489f3df2d90392e47d9e8b32941032",
        },
    ),
    "raster": (
        "raster",
        (),
        {
            "summary.json": "4b145f86814cc5006bf2976cb7895aa3e9bb6a64833400afe2488fe81ad1916a",
            "timeseries.npz": "8ff0f797fa42641cda6eb91301e50e59e49f2a252ec7fbdfc299bc1a8d273179",
            "run.mcap": "f540aa8789bc1a66ede03d97c5562943330069fc66dc0dc2a5d8ac8cd30ed7e8",
            "run.tlog": "201f7c818864189dd6b3f28ef1d9d4606b34cca4395f8bced029b4ceec7d7e36",
            "run.log": "f2f366aab19642114a4894a11c4e559145000a2d0c225114057206967d9f7b00",
        },
    ),
    "spiral-full-chain": (
        "spiral",
        (*SHORT, "--set", "actuators=full"),
        {
            "summary.json": "60599e46c4f77274113373457bf958685a733079a3ca26cae1f60aa04fb1d2bc",
            "timeseries.npz": "4e071412912e6f42b15baf6e9b09a77eefcad5cee471ca044e8fb677b15484de",
            "run.mcap": "4b7b49d64f4a7af1fb900a829960379b9662b2133fc9f6fffb530ba77cd6f0e1",
            "run.tlog": "eef0af4992aa9cf2989acaaca201c1693544f1815908366f65341375a1ab0ff5",
            "run.log": "bfa66c552d716b1892f6389ed0e99a6247ec9b86a9a3bfe20bc6884fc8c636b5",
        },
    ),
    "spiral-faults": (
        "spiral",
        (*SHORT, *FAULTS),
        {
            "summary.json": "ea5d683b59813360dc51682934101716b18a5339014b9787b8f8ae64a0a87f1f",
            "timeseries.npz": "a8990b0c15dda09f9d452c7cd4c7d3f16b85baea55dec5a49be48b6a5955e17d",
            "run.mcap": "d4c739968553e6c0c733b46476abbe067bb473bdbcaa1e45104e62cda10b678d",
            "run.tlog": "4a8fff4912fcbea2924051f9031744db0ea08778b47bc1006ffb8132475d1d90",
            "run.log": "1a29976fd6dcacca7ccd9cd522a9b0893dc2b3ccf709dfcf41c33520d43b6b99",
        },
    ),
    "inprocess-spiral": (
        "spiral",
        ("--set", "mode=inprocess"),
        {
            "summary.json": "5067d8826f3042ea44a912e9ae464cc8585e96696274ea39e1d517083fa7f8ce",
            "timeseries.npz": "fe758c04e41c4a605a39863af95dba18d487bdd49e2b396b50dd59e806c5c85a",
        },
    ),
    "inprocess-spiral-full-chain": (
        "spiral",
        ("--set", "mode=inprocess", "--set", "actuators=full"),
        {
            "summary.json": "39e0d086aa01d36252f6cd3c6a075757f3b73c4dad4c61b406d33d70f565d363",
            "timeseries.npz": "481ee4fa86d503ca5667d19f0ffcc7fe63b64d9f9cc17f5fa01bafa3fe4fdf89",
        },
    ),
}


def _run(name: str, out: Path) -> dict[str, str]:
    scenario, extra, _ = CASES[name]
    argv = ["run", scenario, "--out", str(out), "--quiet", "--set", "output.figures=false"]
    assert main([*argv, *extra]) == 0
    return {
        p.name: hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(out.iterdir())
        if p.name != "run_info.json"
    }


@pytest.mark.parametrize("name", sorted(CASES))
def test_outputs_unchanged(name: str, tmp_path: Path) -> None:
    got = _run(name, tmp_path / name)
    want = CASES[name][2]
    assert sorted(got) == sorted(want), f"{name}: files written {sorted(got)}"
    for filename, digest in want.items():
        assert got[filename] == digest, f"{name}/{filename} changed"
