"""Where the live stride segmentation runs: in one helper process per server process (default).

A window's segmentation is 5-10 ms of numpy calls on small arrays, which hold the GIL between
calls; in a thread of the server, every live session's packets waited for it (20 sessions with
JSON frames: p99 25 ms with the thread, 7 ms with no segmentation at all; docs/performance.md).
In a process of its own it shares no GIL with the event loop, and on a machine with a free core it
runs beside it.

A thread (one, shared) is still used for a segmentation function that cannot be pickled (a test's
stand-in), when the setting ``live_strides_process`` is off (``KNEETRACK_LIVE_STRIDES_PROCESS=false``), when the process
cannot be started, and for a job whose process died (the job is run again in the thread, so no
stride is lost; the next job gets a new process).
"""

from __future__ import annotations

import asyncio
import logging
import multiprocessing
import os
import pickle
import threading
import time
from collections.abc import Callable
from concurrent.futures import Executor, ProcessPoolExecutor, ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

log = logging.getLogger(__name__)

NICE = 5  # the helper yields the CPU to the server's event loop: strides may wait, angles should not
PARENT_CHECK_S = 1.0  # how often the helper checks that its server process still runs

_THREAD = ThreadPoolExecutor(max_workers=1, thread_name_prefix="live-strides")
_lock = threading.Lock()
_process: ProcessPoolExecutor | None = None
_picklable: dict[Any, bool] = {}
use_process = True  # the setting live_strides_process (LiveHub sets it)


def _init_helper(server_pid: int) -> None:
    try:
        os.nice(NICE)
    except OSError:  # not allowed here: it runs at the server's priority
        pass
    threading.Thread(target=_exit_with_server, args=(server_pid,), daemon=True, name="server-watch").start()


def _exit_with_server(server_pid: int) -> None:
    """A server killed with SIGKILL cannot stop its helper, which would wait for work forever (the
    executor's queue never reports the end: the helper holds a writer of it too): it exits itself."""
    while True:
        time.sleep(PARENT_CHECK_S)
        if os.getppid() != server_pid:
            os._exit(0)


def _can_pickle(fn: Callable) -> bool:
    known = _picklable.get(fn)
    if known is None:
        try:
            pickle.dumps(fn)
            known = True
        except Exception:  # a lambda or a local function (tests): the thread
            known = False
        _picklable[fn] = known
    return known


def _process_pool() -> ProcessPoolExecutor | None:
    global _process
    with _lock:
        if _process is None:
            try:  # spawn, not fork: the server has threads (and locks held in them)
                _process = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"),
                                               initializer=_init_helper, initargs=(os.getpid(),))
            except Exception as exc:  # pragma: no cover - e.g. no /dev/shm
                log.warning("live strides: no helper process (%s); segmenting in a thread", exc)
                return None
        return _process


def _discard(pool: Executor) -> None:
    global _process
    with _lock:
        if _process is pool:
            _process = None
    pool.shutdown(wait=False, cancel_futures=True)


def executor_for(*fns: Callable) -> Executor:
    """The process pool when every one of ``fns`` is picklable (and ``use_process``), else the thread."""
    if use_process and all(_can_pickle(fn) for fn in fns):
        return _process_pool() or _THREAD
    return _THREAD


def warm() -> None:
    """Start the helper process now (its imports take ~0.5 s), not at the first live session's window."""
    pool = executor_for(warm)
    if pool is not _THREAD:
        pool.submit(os.getpid)


async def run(fn: Callable, *args: Any) -> Any:
    """``fn(*args)`` in the helper process (or the thread, when ``fn`` or a function among ``args`` cannot
    be pickled); a job whose process died runs again in the thread."""
    loop = asyncio.get_running_loop()
    pool = executor_for(fn, *(a for a in args if callable(a)))
    try:
        return await loop.run_in_executor(pool, fn, *args)
    except (BrokenProcessPool, pickle.PicklingError) as exc:
        if pool is _THREAD:
            raise
        log.warning("live strides: the helper process failed (%s); this window is segmented in a thread "
                    "and the next one gets a new process", exc)
        _discard(pool)
        return await loop.run_in_executor(_THREAD, fn, *args)
