"""Chunked, resumable evaluation of a CasADi function over many parameter sets and poses.

One sweep evaluates ``function(q, p) -> y[m]`` for every pose in ``poses`` (P x 2, rad) and every
row of ``samples`` (N x k). The work is cut into deterministic chunks (pose, sample range), each a
vectorised ``function.map(n)`` call, run in this process, in a local process pool or on a Dask
distributed cluster. Every chunk is a pure function of its inputs, so the numbers do not depend on
where or in which order the chunks run.

With an ``out_dir`` each finished chunk is written atomically as ``.npy`` next to a manifest of the
run's settings; a later call with the same settings loads the finished chunks and computes only the
rest, and a call with different settings is refused (it would mix two runs).
"""
from __future__ import annotations

import collections
import concurrent.futures as cf
import contextlib
import hashlib
import json
import math
import multiprocessing
import os
import pickle
import sys
from pathlib import Path
from typing import Callable, Iterator

import casadi as ca
import numpy as np

from anklecore.errors import AnkleRehabError
from anklecore.io import atomic_write, write_json_atomic

DEFAULT_CHUNK_SIZE = 500
DEFAULT_CONNECT_TIMEOUT_S = 5.0
# Below this many evaluations a process pool costs more (start-up, model transfer) than it saves.
AUTO_POOL_MIN_EVALUATIONS = 100_000
MANIFEST_NAME = "manifest.json"

# Per-process caches keyed by the function's content hash (function_key): deserialised functions
# (workers deserialise once) and their maps. Bounded: the last few are kept.
_CACHE_SIZE = 8
_FUNCTIONS: "collections.OrderedDict[str, ca.Function]" = collections.OrderedDict()
_MAPPED: "collections.OrderedDict[tuple[str, int, int], ca.Function]" = collections.OrderedDict()


def _remember(cache: collections.OrderedDict, key, value):
    cache[key] = value
    cache.move_to_end(key)
    while len(cache) > _CACHE_SIZE:
        cache.popitem(last=False)
    return value


UNSERIALISABLE = "unserialisable-"


def function_key(function: ca.Function) -> str:
    """Content hash of a CasADi function (its serialised form). Functions CasADi cannot serialise
    (Python callbacks) get a key from their signature and the ``UNSERIALISABLE`` prefix: they run
    in this process only, single-threaded."""
    # CasADi serialises a callback node but cannot read it back, so look for callbacks explicitly.
    has_callback = any(f.class_name() == "CallbackInternal" for f in [function, *function.find_functions()])
    if not has_callback:
        try:
            return hashlib.sha256(function.serialize().encode()).hexdigest()[:16]
        except RuntimeError:
            pass
    return UNSERIALISABLE + hashlib.sha256(str(function).encode()).hexdigest()[:16]


def local_threads() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def _mapped(key: str, function: ca.Function, n: int, threads: int) -> ca.Function:
    # Threads only for pure CasADi functions (a Python callback would need the GIL in each thread).
    threads = 1 if key.startswith(UNSERIALISABLE) else max(1, min(threads, n))
    mapped = _MAPPED.get((key, n, threads))
    if mapped is None:
        mapped = function.map(n, "thread", threads) if threads > 1 else function.map(n)
    return _remember(_MAPPED, (key, n, threads), mapped)


def eval_chunk(function: ca.Function, key: str, q: np.ndarray, samples: np.ndarray, threads: int = 1) -> np.ndarray:
    """Evaluate ``function`` at pose ``q`` for each row of ``samples`` (columns of a CasADi map,
    each evaluated on its own, so the split into threads or chunks leaves the numbers unchanged);
    returns (n, m)."""
    n = samples.shape[0]
    out = _mapped(key, function, n, threads)(np.tile(np.asarray(q, float).reshape(2, 1), (1, n)), samples.T)
    return np.asarray(out, dtype=float).T.reshape(n, -1)


def _worker_init(key: str, blob: bytes) -> None:
    _remember(_FUNCTIONS, key, pickle.loads(blob))


def _worker_eval(key: str, blob, q, samples):
    """Runs in a pool process or on a Dask worker; ``blob`` is the pickled function (or None)."""
    function = _FUNCTIONS.get(key)
    if function is None:
        function = pickle.loads(blob)
    return eval_chunk(_remember(_FUNCTIONS, key, function), key, q, samples)


def chunk_tasks(n_poses: int, n_samples: int, chunk_size: int) -> list[tuple[str, int, int, int]]:
    """Deterministic task list: (task id, pose index, first sample, end sample)."""
    return [
        (f"pose{i:03d}_s{start:07d}", i, start, min(start + chunk_size, n_samples))
        for i in range(n_poses)
        for start in range(0, n_samples, chunk_size)
    ]


def _array_hash(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a, dtype=float).tobytes()).hexdigest()[:16]


class _Checkpoint:
    """Finished chunks of one sweep in one folder, guarded by a manifest of the settings."""

    def __init__(self, folder: Path, settings: dict, resume: bool):
        self.folder = folder
        folder.mkdir(parents=True, exist_ok=True)
        manifest = folder / MANIFEST_NAME
        if manifest.exists():
            try:
                saved = json.loads(manifest.read_text())
            except (OSError, json.JSONDecodeError) as exc:
                raise AnkleRehabError(f"{manifest}: unreadable sweep manifest ({exc}); delete the folder or "
                                      "run without resuming") from None
            if resume and saved != settings:
                diff = sorted(k for k in set(saved) | set(settings) if saved.get(k) != settings.get(k))
                raise AnkleRehabError(
                    f"{folder}: a saved sweep with different settings is there (differs in: {', '.join(diff)}); "
                    "use another output folder or start afresh (resume=False / --fresh)")
            if not resume:
                for path in folder.glob("pose*_s*.npy"):
                    path.unlink()
        write_json_atomic(manifest, settings)

    def path(self, task_id: str) -> Path:
        return self.folder / f"{task_id}.npy"

    def load(self, task_id: str, shape: tuple[int, int]) -> np.ndarray | None:
        path = self.path(task_id)
        if not path.exists():
            return None
        try:
            data = np.load(path, allow_pickle=False)
        except (OSError, ValueError):
            return None  # damaged file: recompute the chunk
        return data if data.shape == shape else None

    def save(self, task_id: str, data: np.ndarray) -> None:
        with atomic_write(self.path(task_id), "wb") as handle:
            np.save(handle, data, allow_pickle=False)


def probe_scheduler(address: str, timeout_s: float, what: str = "scheduler", hint: str = "") -> None:
    """That something at ``address`` answers as a Dask scheduler within ``timeout_s`` (s): the whole
    exchange (connect, one ``identity`` request, its reply) is bounded, because at a port where
    something else listens, silent or sending garbage, ``distributed.Client`` waits for ever or
    fails deep inside. ``AnkleRehabError`` naming the address and the reason if not; ``what`` and
    ``hint`` word it for the caller (the CLI says ``--scheduler``)."""
    import asyncio

    if not (isinstance(timeout_s, (int, float)) and math.isfinite(timeout_s) and timeout_s > 0):
        raise AnkleRehabError(f"{what}: connect timeout = {timeout_s!r} s, expected a positive finite number")
    if "://" not in address:
        address = "tcp://" + address
    if not address.startswith(("tcp://", "tls://")):
        raise AnkleRehabError(f"{what} = {address!r}: expected 'local' or an address like tcp://host:8786")

    async def identity():
        from distributed.comm import connect

        comm = await connect(address, timeout=timeout_s)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    try:
        reply = asyncio.run(asyncio.wait_for(identity(), timeout_s))
    except (asyncio.TimeoutError, TimeoutError):
        reason = "no answer"
    except OSError as exc:  # refused (retried until the timeout), unresolvable, unreachable
        reason = "no answer" if "timed out" in str(exc).lower() else \
            f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else exc.strerror}"[:200]
    except Exception as exc:  # bytes that are not Dask's protocol (they can decode to anything)
        reason = f"the reply is not Dask's protocol ({type(exc).__name__})"
    else:
        if isinstance(reply, dict) and reply.get("type") == "Scheduler":
            return
        reason = "what answers there is not a Dask scheduler"
    raise AnkleRehabError(f"{what} {address!r}: cannot connect within {timeout_s:g} s ({reason}); check the "
                          f"address (tcp://host:port) and that a dask scheduler runs there{hint}")


@contextlib.contextmanager
def dask_client(scheduler, timeout_s: float = DEFAULT_CONNECT_TIMEOUT_S, n_workers: int = 2) -> Iterator:
    """A ``dask.distributed.Client`` for ``scheduler``: an existing Client (used as is), ``"local"``
    (a small in-process ``LocalCluster``) or a scheduler address such as ``tcp://host:8786``, which
    must answer as a Dask scheduler within ``timeout_s`` (:func:`probe_scheduler`; else
    ``AnkleRehabError``)."""
    from dask.distributed import Client, LocalCluster

    if isinstance(scheduler, Client):
        yield scheduler
        return
    if not isinstance(scheduler, str) or not scheduler.strip():
        raise AnkleRehabError(f"scheduler: expected 'local' or an address like tcp://host:8786, got {scheduler!r}")
    if scheduler == "local":
        # Threads, not processes: starts in well under a second and needs no pickling to workers.
        with LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=False,
                          dashboard_address=None) as cluster, Client(cluster) as client:
            yield client
        return
    probe_scheduler(scheduler, timeout_s)   # bounded: Client() alone can wait for ever at a non-Dask port
    try:
        client = Client(scheduler, timeout=f"{timeout_s}s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise AnkleRehabError(
            f"scheduler {scheduler!r}: cannot connect within {timeout_s:g} s ({exc}); check the address "
            "(tcp://host:port) and that a dask scheduler runs there") from None
    try:
        yield client
    finally:
        client.close()


def _auto_workers(workers, n_evaluations: int) -> int:
    if workers is None:
        if n_evaluations < AUTO_POOL_MIN_EVALUATIONS:
            return 1
        return max(1, os.cpu_count() or 1)
    try:
        workers = int(workers)
    except (TypeError, ValueError):
        raise AnkleRehabError(f"workers: expected a positive integer, got {workers!r}") from None
    if workers < 1:
        raise AnkleRehabError(f"workers = {workers} is outside the allowed range [1, inf)")
    return workers


def evaluate(
    function: ca.Function,
    poses: np.ndarray,
    samples: np.ndarray,
    *,
    chunk_size: int = DEFAULT_CHUNK_SIZE,
    scheduler=None,
    workers: int | None = None,
    out_dir: str | os.PathLike | None = None,
    settings: dict | None = None,
    resume: bool = True,
    progress: bool = True,
    description: str = "sweep",
    on_chunk: Callable[[str], None] | None = None,
    connect_timeout_s: float = DEFAULT_CONNECT_TIMEOUT_S,
) -> tuple[np.ndarray, dict]:
    """Evaluate ``function`` at every pose and sample: returns ``(Y, stats)`` with ``Y`` of shape
    (P, N, m) and ``stats = {"chunks", "loaded", "computed", "backend"}``.

    ``scheduler``: None (local), ``"local"`` (Dask LocalCluster), an address or a Client.
    ``workers``: local process count (None: a pool only for large sweeps). ``on_chunk(task_id)`` is
    called after each finished chunk is stored (an exception there stops the sweep; what was stored
    stays). ``settings`` (JSON-able) goes into the manifest with the hashes of the inputs.
    """
    from tqdm.auto import tqdm

    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    samples = np.atleast_2d(np.asarray(samples, dtype=float))
    if poses.shape[1] != 2:
        raise AnkleRehabError(f"poses: expected shape (P, 2), got {poses.shape}")
    if samples.shape[1] != function.numel_in(1):
        raise AnkleRehabError(f"samples: expected {function.numel_in(1)} columns, got {samples.shape[1]}")
    chunk_size = int(chunk_size)
    if chunk_size < 1:
        raise AnkleRehabError(f"chunk_size = {chunk_size} is outside the allowed range [1, inf)")
    key = function_key(function)
    n_out = function.numel_out(0)
    P, N = poses.shape[0], samples.shape[0]
    tasks = chunk_tasks(P, N, chunk_size)
    result = np.empty((P, N, n_out))

    checkpoint = None
    if out_dir is not None:
        manifest = dict(settings or {})
        manifest.update(function=key, poses=_array_hash(poses), samples=_array_hash(samples),
                        n_poses=P, n_samples=N, n_outputs=n_out, chunk_size=chunk_size)
        checkpoint = _Checkpoint(Path(out_dir), manifest, resume)

    todo, loaded = [], 0
    for task in tasks:
        task_id, i, a, b = task
        data = checkpoint.load(task_id, (b - a, n_out)) if checkpoint else None
        if data is None:
            todo.append(task)
        else:
            result[i, a:b] = data
            loaded += 1

    def finish(task, data):
        task_id, i, a, b = task
        result[i, a:b] = data
        if checkpoint:
            checkpoint.save(task_id, data)
        bar.update(1)
        if on_chunk:
            on_chunk(task_id)

    n_workers = _auto_workers(workers, P * N) if scheduler is None else 0
    threads = local_threads()
    backend = "dask" if scheduler is not None else ("process-pool" if n_workers > 1 and len(todo) > 1 else "local")
    if backend != "local" and key.startswith(UNSERIALISABLE):
        raise AnkleRehabError(f"function {function.name()}: holds a Python callback, which cannot be sent to "
                              f"other processes ({backend}); run it locally (no scheduler, workers=1)")
    with tqdm(total=len(tasks), initial=loaded, desc=description, disable=not progress, file=sys.stderr,
              leave=False) as bar:
        if backend == "local":
            for task in todo:
                _, i, a, b = task
                finish(task, eval_chunk(function, key, poses[i], samples[a:b], threads))
        elif backend == "process-pool":
            blob = pickle.dumps(function)
            ctx = multiprocessing.get_context("spawn")  # fork is unsafe with the threads tqdm/dask may hold
            with cf.ProcessPoolExecutor(max_workers=min(n_workers, len(todo)), mp_context=ctx,
                                        initializer=_worker_init, initargs=(key, blob)) as pool:
                futures = {pool.submit(_worker_eval, key, None, poses[t[1]], samples[t[2]:t[3]]): t for t in todo}
                try:
                    for future in cf.as_completed(futures):
                        finish(futures[future], future.result())
                except BaseException:
                    for future in futures:
                        future.cancel()
                    raise
        else:
            from dask.distributed import as_completed

            with dask_client(scheduler, connect_timeout_s) as client:
                blob = client.scatter(pickle.dumps(function), broadcast=True)
                futures = {}
                for task in todo:
                    task_id, i, a, b = task
                    fut = client.submit(_worker_eval, key, blob, poses[i], samples[a:b],
                                        key=f"anklerehab-sensitivity-{key}-{_array_hash(samples[a:b])}-{task_id}-"
                                            f"{_array_hash(poses[i])}", pure=False)
                    futures[fut] = task
                try:
                    for fut in as_completed(list(futures)):
                        finish(futures[fut], np.asarray(fut.result()))
                finally:
                    client.cancel(list(futures))
    return result, {"chunks": len(tasks), "loaded": loaded, "computed": len(todo), "backend": backend}
