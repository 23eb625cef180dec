"""Where the frames are processed: a local process pool, or a Dask distributed cluster.

Both sit behind one small interface (`submit`, `wait_one`, `close`, `workers`). A
cluster is checked before processing touches the dataset: the address is parsed here
(distributed's own parser answers a malformed address with an AssertionError after
its connect timeout), the scheduler must answer within `timeout_s`, at least one worker
must be there, and every worker must see the dataset at the same absolute path and
hold the calibration that was sent to it. Each failure is a `ClusterError` of one line
that says what to check.
"""

from __future__ import annotations

import hashlib
import logging
import multiprocessing
import os
import re
import socket
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from pathlib import Path

from .errors import ProcessingError

# tcp://HOST:PORT or HOST:PORT; HOST a name, an IPv4 address or a bracketed IPv6 one.
_ADDRESS = re.compile(r"^(?:(?P<scheme>[a-z]+)://)?(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(?P<port>[0-9]{1,5})$")


class ClusterError(ProcessingError):
    """The Dask cluster cannot be used (address, scheduler, workers); nothing was touched."""


def scheduler_address(text: str) -> str:
    """`text` as a `tcp://HOST:PORT` address, or a ClusterError saying what is wrong with it.

    Examples
    --------
    >>> scheduler_address("10.0.0.5:8786")
    'tcp://10.0.0.5:8786'
    >>> scheduler_address("tcp://[::1]:8786")
    'tcp://[::1]:8786'
    """
    m = _ADDRESS.match(text.strip())
    if not m:
        raise ClusterError(f"--scheduler {text!r}: not a scheduler address; give tcp://HOST:PORT "
                           "(what `dask scheduler` prints as 'Scheduler at:')")
    if m["scheme"] not in (None, "tcp"):
        raise ClusterError(f"--scheduler {text!r}: only tcp:// schedulers are supported")
    port = int(m["port"])
    if not 0 < port < 65536:
        raise ClusterError(f"--scheduler {text!r}: port {port} is outside 1-65535")
    return f"tcp://{m['host']}:{port}"


@contextmanager
def _quiet_distributed():
    """distributed logs its retries and shutdown at WARNING/ERROR; our one line says it all."""
    logger = logging.getLogger("distributed")
    level = logger.level
    logger.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        logger.setLevel(level)


def probe_worker(root: str, plan_sha256: str, frame: str | None, frame_bytes: int, context) -> dict:
    """Run on one worker: can it see this dataset, and did the calibration reach it?"""
    import btfrig

    here = {"host": socket.gethostname(), "btfrig": btfrig.__version__, "problem": None}
    plan = Path(root) / "plan.yaml"
    try:
        if hashlib.sha256(plan.read_bytes()).hexdigest() != plan_sha256:
            here["problem"] = f"{plan} is another dataset's plan"
        elif frame and (Path(root) / frame).stat().st_size != frame_bytes:
            here["problem"] = f"{Path(root) / frame} differs in size from the frame the session stored"
    except OSError as exc:
        here["problem"] = f"cannot read {exc.filename or root} ({exc.strerror or exc})"
    here["calibration_sha256"] = getattr(getattr(context, "calibration", None), "sha256", None)
    return here


class LocalPool:
    """A process pool on this machine; the context is sent once to each process."""

    def __init__(self, context, *, workers: int, initializer) -> None:
        # forkserver, not fork: rawpy (LibRaw with OpenMP) can deadlock in a forked child.
        self.pool = ProcessPoolExecutor(max_workers=workers, initializer=initializer, initargs=(context,),
                                        mp_context=multiprocessing.get_context("forkserver"))
        self.workers = workers
        self.description = f"local pool of {workers}"

    def submit(self, fn, job):
        return self.pool.submit(fn, job)

    def wait_one(self, futures: list) -> list:
        from concurrent.futures import FIRST_COMPLETED, wait

        return list(wait(futures, return_when=FIRST_COMPLETED)[0])

    def close(self) -> None:
        self.pool.shutdown()


class DaskCluster:
    """A connected Dask client with at least one worker (see the module docstring)."""

    def __init__(self, address: str, *, timeout_s: float) -> None:
        from distributed import Client

        self.address = scheduler_address(address)
        self.timeout_s = timeout_s
        self.ctx = None
        with _quiet_distributed():
            try:
                self.client = Client(self.address, timeout=f"{timeout_s}s")
            except (OSError, TimeoutError) as exc:
                raise ClusterError(f"no Dask scheduler answers at {self.address} within {timeout_s:g} s "
                                   f"({_first_line(exc)}): is `dask scheduler` running there, and is the port "
                                   "open from this machine?") from None
            try:
                self.client.wait_for_workers(1, timeout=timeout_s)
            except (OSError, TimeoutError):
                self.client.close()
                raise ClusterError(f"the Dask scheduler at {self.address} has no workers (waited {timeout_s:g} s): "
                                   f"start `dask worker {self.address}` on the machines that process") from None
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})))
        self.description = f"Dask scheduler {self.address}, {self.workers} workers"

    def send(self, context, *, root: Path, plan_sha256: str, frame: tuple[str, int] | None, calibration_sha256: str) -> None:
        """Send the context to every worker and check each one sees the dataset (ClusterError if not)."""
        import btfrig

        with _quiet_distributed():
            self.ctx = self.client.scatter(context, broadcast=True)
            names, sizes = (frame if frame else (None, 0))
            futures = {w: self.client.submit(probe_worker, str(root), plan_sha256, names, sizes, self.ctx,
                                             workers=[w], allow_other_workers=False, pure=False)
                       for w in self.client.scheduler_info()["workers"]}
            for w, fut in futures.items():
                try:
                    seen = fut.result(timeout=max(60.0, 6 * self.timeout_s))
                except Exception as exc:  # noqa: BLE001 - a worker's import or pickling failure, its timeout
                    self.close()
                    raise ClusterError(f"Dask worker {w} cannot run btfrig's processing ({_first_line(exc)}): "
                                       f"install btfrig {btfrig.__version__} in the workers' environment") from None
                if seen["problem"]:
                    self.close()
                    raise ClusterError(f"Dask worker {w} ({seen['host']}): {seen['problem']}: every worker must see "
                                       f"the dataset at {root} (a shared folder mounted at the same path)")
                if seen["btfrig"] != btfrig.__version__:
                    self.close()
                    raise ClusterError(f"Dask worker {w} ({seen['host']}) runs btfrig {seen['btfrig']}, this machine "
                                       f"{btfrig.__version__}: install the same version on every worker")
                if seen["calibration_sha256"] != calibration_sha256:
                    self.close()
                    raise ClusterError(f"Dask worker {w} ({seen['host']}) holds calibration "
                                       f"{seen['calibration_sha256']}, not the {calibration_sha256} sent to it")

    def submit(self, fn, job):
        return self.client.submit(fn, job, self.ctx, pure=False)

    def wait_one(self, futures: list) -> list:
        from distributed import wait

        return list(wait(futures, return_when="FIRST_COMPLETED")[0])

    def close(self) -> None:
        with _quiet_distributed():
            self.client.close()


def _first_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) < 160 else text[:157] + "..."


def default_workers() -> int:
    return os.cpu_count() or 1
