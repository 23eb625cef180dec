"""`btfrig process --scheduler` against real `dask scheduler` and `dask worker` processes
on localhost (issue 17): scheduler trouble is one line and touches nothing, every worker
must see the dataset, and a relative dataset path works on the workers.

A worker that cannot see the dataset is a real worker started in its own mount
namespace (`unshare`), with an empty tmpfs over the folder that holds the dataset.
"""

from __future__ import annotations

import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from btfrig.cli import main
from btfrig.processing.pipeline import PROCESSING_JOURNAL, PROCESSING_MANIFEST
from btfrig.processing.store import STORE_NAME

DASK = Path(sys.executable).with_name("dask")
STARTUP_S = 120.0  # simavr-style generosity: the machine is shared and often loaded


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _fresh(small: dict, dest: Path) -> Path:
    """An unprocessed copy of the small dataset."""
    shutil.copytree(small["ds"], dest, ignore=shutil.ignore_patterns(STORE_NAME, PROCESSING_JOURNAL, PROCESSING_MANIFEST))
    return dest


def _untouched(ds: Path) -> bool:
    return not any((ds / name).exists() for name in (STORE_NAME, PROCESSING_JOURNAL, PROCESSING_MANIFEST))


def _workers(address: str) -> int:
    from distributed import Client

    with Client(address, timeout="30s") as client:
        return len(client.scheduler_info()["workers"])


def _wait_for_workers(address: str, n: int) -> None:
    deadline = time.monotonic() + STARTUP_S
    while _workers(address) != n:
        assert time.monotonic() < deadline, f"{n} Dask workers did not register at {address}"
        time.sleep(0.5)


def _stop(proc: subprocess.Popen) -> None:
    proc.terminate()
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory):
    """A `dask scheduler` process with no workers; yields its address."""
    port = _free_port()
    log = tmp_path_factory.mktemp("dask") / "scheduler.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen([str(DASK), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                                 "--no-dashboard"], stdout=out, stderr=subprocess.STDOUT)
    address = f"tcp://127.0.0.1:{port}"
    deadline = time.monotonic() + STARTUP_S
    while True:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            break
        except OSError:
            assert proc.poll() is None, log.read_text()
            assert time.monotonic() < deadline, "dask scheduler did not start"
            time.sleep(0.2)
    yield address
    _stop(proc)


def _worker(address: str, cwd: Path, *, hide: Path | None = None) -> subprocess.Popen:
    argv = [str(DASK), "worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard",
            "--local-directory", str(cwd)]
    if hide is not None:  # its own mount namespace, an empty tmpfs over `hide`
        argv = ["unshare", "--user", "--map-root-user", "--mount", "sh", "-c",
                f'mount -t tmpfs none "{hide}" && exec "$@"', "sh", *argv]
    return subprocess.Popen(argv, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _process(capsys, ds, cal, scheduler: str, *extra: str) -> tuple[int, str, str]:
    code = main(["process", str(ds), "--calibration", str(cal), "--scheduler", scheduler, "--json", *extra])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("address, says", [
    ("foo::bar", "--scheduler 'foo::bar': not a scheduler address; give tcp://HOST:PORT"),
    ("127.0.0.1:notaport", "not a scheduler address"),
    ("tls://127.0.0.1:8786", "only tcp:// schedulers are supported"),
])
def test_a_malformed_address_is_one_line_at_once(small_processed, tmp_path, capsys, address, says):
    ds = _fresh(small_processed, tmp_path / "ds")
    t0 = time.monotonic()
    code, out, err = _process(capsys, ds, small_processed["cal"], address)
    assert code == 1 and out == ""
    assert len(err.strip().splitlines()) == 1 and says in err
    assert time.monotonic() - t0 < 10 and _untouched(ds)


def test_an_unused_port_is_one_line_after_the_timeout_and_touches_nothing(small_processed, tmp_path, capsys):
    ds = _fresh(small_processed, tmp_path / "ds")
    address = f"tcp://127.0.0.1:{_free_port()}"
    t0 = time.monotonic()
    code, out, err = _process(capsys, ds, small_processed["cal"], address, "--scheduler-timeout", "2")
    assert code == 1 and out == ""
    assert err.strip().splitlines() == [err.strip()]
    assert f"no Dask scheduler answers at {address} within 2 s" in err and "is `dask scheduler` running there" in err
    assert time.monotonic() - t0 < 30 and _untouched(ds)


def test_workers_the_dataset_and_a_relative_path(small_processed, scheduler, tmp_path, capsys, monkeypatch):
    """In order on one scheduler: no workers; a worker that cannot see the dataset; a
    worker that can, given the dataset as a path relative to this process's folder."""
    hidden = tmp_path / "shared"
    ds = _fresh(small_processed, hidden / "ds")
    code, out, err = _process(capsys, ds, small_processed["cal"], scheduler, "--scheduler-timeout", "2")
    assert code == 1 and out == "" and len(err.strip().splitlines()) == 1
    assert f"the Dask scheduler at {scheduler} has no workers (waited 2 s): start `dask worker {scheduler}`" in err
    assert _untouched(ds)

    blind = _worker(scheduler, tmp_path, hide=hidden)
    try:
        _wait_for_workers(scheduler, 1)
        code, out, err = _process(capsys, ds, small_processed["cal"], scheduler)
        assert code == 1 and out == "" and len(err.strip().splitlines()) == 1, err
        assert f"cannot read {ds / 'plan.yaml'}" in err and f"every worker must see the dataset at {ds}" in err
        assert _untouched(ds)
    finally:
        _stop(blind)
    _wait_for_workers(scheduler, 0)

    elsewhere = tmp_path / "worker-home"
    elsewhere.mkdir()
    seeing = _worker(scheduler, elsewhere)  # its own working folder: a relative path would not be found there
    try:
        _wait_for_workers(scheduler, 1)
        monkeypatch.chdir(hidden)
        code, out, err = _process(capsys, Path("ds"), small_processed["cal"], scheduler)
        assert code == 0, err
        assert '"processed": 2' in out and '"failed": {}' in out
    finally:
        _stop(seeing)
