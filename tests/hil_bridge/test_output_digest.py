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
faster hot path is checked byte for byte against them. Since then the summary and the
recording carry one more configuration key, ``realtime.qemu_input_us`` (its line alone
differs in the summary; the time series, tlog and candump logs are unchanged). Then the
observer's gap gains (the first sample after missed ticks corrected with gains placed for
the gap): of the pinned runs only the short faulted one has a missed fix (the UART bit
errors), and its files change; its RMS errors agree to 0.1 mm.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from hil_bridge.cli import main

pytestmark = pytest.mark.slow  # seven whole runs, hashed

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
            "summary.json": "3d1bbd55a472f5593ab2ece266ff9cfea07aa7230396b38c865400371a39ff31",
            "timeseries.npz": "bd0c997de673ed17f1f4da6e5e87fac034489f3df2d90392e47d9e8b32941032",
            "run.mcap": "2c81fdcf2664f439b84e52663451e7684dfc346edee905703040d03b641ceb67",
            "run.tlog": "e343344bb531d869d064b98521aecc70874b2d8b84758e37925c0abade18fe19",
            "run.log": "cae14a438616fc0398f9328e1901bb650df4939fa6f5d8f67982e2eba84545db",
        },
    ),
    "spiral-unrecorded": (
        "spiral",
        ("--set", "output.mcap=false"),
        {
            "summary.json": "05e322ebf4fdf4c02149c3c1e28582adde8df2358b9e821f60e8f2acf434a37e",
            "timeseries.npz": "bd0c997de673ed17f1f4da6e5e87fac034489f3df2d90392e47d9e8b32941032",
        },
    ),
    "raster": (
        "raster",
        (),
        {
            "summary.json": "c06568bb9f21fd01b06af4335566e7b28f7e5b75aa52c6868e429f363e8ae32c",
            "timeseries.npz": "8ff0f797fa42641cda6eb91301e50e59e49f2a252ec7fbdfc299bc1a8d273179",
            "run.mcap": "964d89deba1615a1f784949718931a1bfddb5dc78c216cfc4a3394f21e0059b8",
            "run.tlog": "201f7c818864189dd6b3f28ef1d9d4606b34cca4395f8bced029b4ceec7d7e36",
            "run.log": "f2f366aab19642114a4894a11c4e559145000a2d0c225114057206967d9f7b00",
        },
    ),
    "spiral-full-chain": (
        "spiral",
        (*SHORT, "--set", "actuators=full"),
        {
            "summary.json": "f6142546d3dc24d3a2e6b88a59d7eb776da9c24355e48007bdaddb144b7f6858",
            "timeseries.npz": "4e071412912e6f42b15baf6e9b09a77eefcad5cee471ca044e8fb677b15484de",
            "run.mcap": "395abc9cb917b2a1efb397b493622a80402b414cb2c03102d10d4284b73bdcb5",
            "run.tlog": "eef0af4992aa9cf2989acaaca201c1693544f1815908366f65341375a1ab0ff5",
            "run.log": "bfa66c552d716b1892f6389ed0e99a6247ec9b86a9a3bfe20bc6884fc8c636b5",
        },
    ),
    "spiral-faults": (
        "spiral",
        (*SHORT, *FAULTS),
        {
            "summary.json": "3bdcfb7cf325bd050cb3ff827316385b411cf353341a1435c499aafaba0f81e8",
            "timeseries.npz": "cd1a513a377cb82ed1d794a057a32f5bacc674d8de3c948ed54ea60d10135644",
            "run.mcap": "1ec06dd57514bded24631bd243b78468607e127df8ef8694e2c70d79e4ee6205",
            "run.tlog": "5606c13d056e1d1446cfeeed3f87fe32fd052da877f24f35d1bf41727d8e9493",
            "run.log": "3d4344e75d0fdf1a6c63406995278d5736aeea8e4a45490170f5c7d0b172559f",
        },
    ),
    "inprocess-spiral": (
        "spiral",
        ("--set", "mode=inprocess"),
        {
            "summary.json": "79da154dbe9d387da4309dbac85c209d351b294cbbc23b101d539088c60b6509",
            "timeseries.npz": "fe758c04e41c4a605a39863af95dba18d487bdd49e2b396b50dd59e806c5c85a",
        },
    ),
    "inprocess-spiral-full-chain": (
        "spiral",
        ("--set", "mode=inprocess", "--set", "actuators=full"),
        {
            "summary.json": "fc543934ddc36cf54c9b48c486dc3757acf90b1464fc58defa54011d4e11b4fd",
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
