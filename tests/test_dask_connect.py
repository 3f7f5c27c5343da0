"""optimize.sensitivity_sweep.dask_client: the connect to a scheduler address is bounded (issue 15,
part 1): at a port where something other than Dask listens (silent, or sending garbage) it fails
with a clear error within its timeout instead of waiting in ``Client`` for ever; a real scheduler
on 127.0.0.1 is used. The probe is the same one the CLI runs (anklerehab sensitivity --scheduler)."""
from __future__ import annotations

import contextlib
import socket
import threading

import pytest

from anklecore.errors import AnkleRehabError
from optimize import sensitivity_sweep as sweep

HANG_GUARD_S = 60.0   # a case still running after this has hung (the timeout under test is 1 s)


class _Server:
    """A TCP server on 127.0.0.1 that is not Dask: silent (accepts, never answers) or garbage."""

    def __init__(self, garbage: bool):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(4)
        self.port = self.sock.getsockname()[1]
        self.conns = []
        self.garbage = garbage
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self):
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.conns.append(conn)
            if self.garbage:
                with contextlib.suppress(OSError):
                    conn.sendall(b"HTTP/1.0 200 OK\r\n\r\n" + bytes(range(256)) * 16)

    def close(self):
        for s in [self.sock, *self.conns]:
            with contextlib.suppress(OSError):
                s.close()


def _connect_in_thread(address: str, timeout_s: float = 1.0):
    """Enter dask_client(address) in a thread (a hang guard): (finished, exception or None)."""
    box = {}

    def run():
        try:
            with sweep.dask_client(address, timeout_s=timeout_s) as client:
                box["client"] = type(client).__name__
        except BaseException as exc:  # noqa: BLE001 - the test inspects it
            box["exc"] = exc

    worker = threading.Thread(target=run, daemon=True)
    worker.start()
    worker.join(HANG_GUARD_S)
    return not worker.is_alive(), box


@pytest.mark.parametrize("garbage, reason", [(False, "no answer"), (True, "not Dask's protocol")])
def test_a_port_that_is_not_dask_is_refused_within_the_timeout(garbage, reason):
    server = _Server(garbage)
    try:
        finished, box = _connect_in_thread(f"tcp://127.0.0.1:{server.port}")
    finally:
        server.close()
    assert finished, "dask_client hung at a port where something other than Dask listens"
    exc = box.get("exc")
    assert isinstance(exc, AnkleRehabError), box
    assert f"scheduler 'tcp://127.0.0.1:{server.port}': cannot connect within 1 s" in str(exc)
    assert reason in str(exc) and "\n" not in str(exc)


def test_a_closed_port_and_bad_addresses_are_clear_errors():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    finished, box = _connect_in_thread(f"127.0.0.1:{port}")    # no scheme: tcp:// is assumed
    assert finished and isinstance(box.get("exc"), AnkleRehabError)
    assert f"'tcp://127.0.0.1:{port}': cannot connect within 1 s" in str(box["exc"])
    with pytest.raises(AnkleRehabError, match="expected 'local' or an address like tcp://host:8786"):
        sweep.probe_scheduler("udp://127.0.0.1:1", 1.0)
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(AnkleRehabError, match="connect timeout"):
            sweep.probe_scheduler("tcp://127.0.0.1:1", bad)


def test_a_real_scheduler_is_used():
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None,
                      protocol="tcp://", host="127.0.0.1") as cluster:
        address = cluster.scheduler_address
        sweep.probe_scheduler(address, 5.0)    # answers as a scheduler: no error
        finished, box = _connect_in_thread(address, timeout_s=5.0)
    assert finished and box.get("client") == "Client", box
