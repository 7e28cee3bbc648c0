"""The Dask cluster a campaign runs on: a local one by default, or an existing scheduler.

Without a scheduler address, a :class:`distributed.LocalCluster` on 127.0.0.1 with one
single-threaded worker process per core (the runs are pure Python: threads would share one
interpreter lock). With one (``--scheduler tcp://HOST:8786`` or ``[campaign] scheduler``),
a client of that scheduler: a cluster started with the stock ``dask scheduler`` and
``dask worker`` commands, dask-jobqueue, Kubernetes — anything that gives an address. The
project ships no scheduler of its own. Before the first run every worker is asked for its
version of the package; a worker without it, or with another version, is refused (its
numbers would not be this version's); then every worker is warmed (:class:`WarmUp`: the
run code imported and one short run made, once per worker process, not in its first row).

A local cluster runs with :data:`LOCAL_CONFIG`: Dask's defaults suit an interactive
cluster, and idle they cost two local workers and their client about 0.1 s of CPU per
second (measured by benchmarks/bench_campaign.py), taken from the runs on a small machine.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import threading
import warnings
from collections.abc import Callable, Iterator

import dask
from distributed import Client, LocalCluster, WorkerPlugin

from hil_bridge.errors import CampaignError

DISTRIBUTION = "tasr-fil"
DEFAULT_DASHBOARD = "127.0.0.1:8787"  # a busy port gives way to a free one
CONNECT_TIMEOUT_S = 30.0  # [s] to reach a scheduler
WORKER_WAIT_S = 120.0  # [s] for a first worker to join an existing scheduler
LOCAL_HOST = "127.0.0.1"
# What a local cluster's processes do between (and during) the runs, at a campaign's pace
# rather than an interactive session's (Dask's defaults: 10 ms, 20 ms, 0.5 s, 0.1 s).
LOCAL_CONFIG = {
    "distributed.worker.profile.enabled": False,  # no stack sampling of the running task
    "distributed.admin.tick.interval": "1s",  # event-loop stall detection, coarser
    "distributed.admin.system-monitor.interval": "2s",  # the dashboard's CPU/memory graphs
    "distributed.worker.memory.monitor-interval": "1s",  # a runaway worker caught within 1 s
}


def default_workers() -> int:
    """One worker per core this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def package_version() -> str:
    """This package's installed version ('' when it is not installed)."""
    import importlib.metadata  # noqa: PLC0415

    try:
        return importlib.metadata.version(DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        return ""


def _check_workers(client: Client) -> dict[str, str]:
    """Every worker's package version; refuse a worker that differs from this client."""
    try:
        versions: dict[str, str] = client.run(package_version)
    except Exception as exc:  # the function could not even be unpickled there
        raise CampaignError(
            f"a worker cannot import the hil_bridge package ({type(exc).__name__}: {exc}); "
            "install tasr-fil on every worker"
        ) from exc
    mine = package_version()
    for address, version in sorted(versions.items()):
        if version != mine:
            raise CampaignError(
                f"worker {address} has tasr-fil {version or '(not installed)'}, this client "
                f"{mine or '(not installed)'}: install the same version on every worker"
            )
    return versions


class IgnoreInterrupt(WorkerPlugin):
    """A local worker ignores Ctrl-C: the client stops the campaign and closes the cluster.

    Ctrl-C reaches every process of the terminal's group; without this each local worker
    would print its own traceback. Workers of an existing cluster are left as they are.
    """

    name = "tasr-ignore-interrupt"

    def setup(self, worker: object) -> None:
        """Runs in the worker process's main thread (its event loop)."""
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)


class WarmUp(WorkerPlugin):
    """Each worker calls ``warm`` once when it starts (a restarted worker too): the run
    code's imports and first-call caches are paid there, not by the worker's first row."""

    name = "tasr-warm-up"

    def __init__(self, warm: Callable[[], object]) -> None:
        self.warm = warm  # pickled by reference: a function of the installed package

    def setup(self, worker: object) -> None:
        """Runs in the worker process as it joins."""
        self.warm()


@contextlib.contextmanager
def connect(
    scheduler: str = "",
    workers: int | None = None,
    dashboard: str | None = DEFAULT_DASHBOARD,
    warm: Callable[[], object] | None = None,
) -> Iterator[Client]:
    """A client of ``scheduler``, or of a local cluster of ``workers`` processes; with
    ``warm``, every worker calls it once before its first task (:class:`WarmUp`)."""
    if scheduler:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise CampaignError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from exc
        with client:
            try:
                client.wait_for_workers(1, timeout=WORKER_WAIT_S)
            except TimeoutError as exc:
                raise CampaignError(
                    f"no worker joined the scheduler {scheduler} within {WORKER_WAIT_S:g} s"
                ) from exc
            _check_workers(client)
            if warm is not None:
                client.register_plugin(WarmUp(warm))
            yield client
        return
    n = default_workers() if workers is None else workers
    if n < 1:
        raise CampaignError(f"--workers = {n} is not allowed: at least 1")
    with contextlib.ExitStack() as stack:
        stack.enter_context(dask.config.set(LOCAL_CONFIG))  # the nannies hand it on
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "port 8787 is in use": another port is taken
            cluster = LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                host=LOCAL_HOST,
                dashboard_address=dashboard,
                silence_logs=logging.ERROR,
            )
        stack.enter_context(cluster)
        client = stack.enter_context(Client(cluster, set_as_default=False))
        client.register_plugin(IgnoreInterrupt())
        _check_workers(client)
        if warm is not None:
            client.register_plugin(WarmUp(warm))
        yield client


def dashboard_link(client: Client) -> str | None:
    """The scheduler's dashboard address, if it serves one."""
    if "dashboard" not in client.scheduler_info().get("services", {}):
        return None
    try:
        link = client.dashboard_link
    except (KeyError, AttributeError):
        return None
    return str(link) if link else None
