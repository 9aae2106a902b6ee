"""Running evaluation units on an existing Dask ``distributed`` cluster (optional extra).

``armbench evaluate --scheduler tcp://host:8786`` (or ``evaluate(..., scheduler=...)``)
submits every unit to the cluster through its ``concurrent.futures`` executor; results come back
to this process, which writes them exactly as a local run does (atomic per unit, resumable,
the same numbers). Workers need armbench installed in the same version.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, Future
from contextlib import contextmanager
from typing import Any

#: How long the cluster may have no worker while units are pending before the run stops [s].
NO_WORKER_TIMEOUT_S = 60.0


class WatchedExecutor(Executor):
    """The Dask client's executor, and a watch on its cluster: :meth:`check_progress` raises
    once the scheduler has had no worker (or could not be reached) for ``timeout_s`` while
    units are pending (a cluster whose last worker died would otherwise be waited on
    forever)."""

    def __init__(self, inner: Executor, client: Any, address: str, timeout_s: float) -> None:
        self._inner, self._client, self.address, self.timeout_s = inner, client, address, timeout_s
        self._idle_since: float | None = None

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future[Any]:
        """Schedule ``fn(*args, **kwargs)`` on the wrapped executor; its future."""
        return self._inner.submit(fn, *args, **kwargs)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Shut the wrapped executor down (as ``Executor.shutdown``)."""
        self._inner.shutdown(wait=wait, cancel_futures=cancel_futures)

    def workers(self) -> int:
        """Workers the scheduler has now (0 when it cannot be reached)."""
        try:
            return len(self._client.nthreads())
        except Exception:  # the scheduler is gone or unreachable: as good as no worker
            return 0

    def check_progress(self, pending: int) -> None:
        """Raise ``TimeoutError`` when the cluster has had no worker for ``timeout_s``."""
        now = time.monotonic()
        if self.workers() > 0:
            self._idle_since = None
            return
        if self._idle_since is None:
            self._idle_since = now
        if now - self._idle_since >= self.timeout_s:
            raise TimeoutError(
                f"the Dask scheduler at {self.address} has had no worker for "
                f"{self.timeout_s:g} s with {pending} unit(s) still pending; start workers "
                f"(dask worker {self.address}) or run without --scheduler (the finished units "
                "are stored: the same command resumes from them)"
            )


@contextmanager
def dask_executor(
    address: str, no_worker_timeout_s: float | None = None
) -> Iterator[WatchedExecutor]:
    """A ``concurrent.futures`` executor on the Dask scheduler at ``address``, watched for a
    cluster without workers (:class:`WatchedExecutor`, default
    :data:`NO_WORKER_TIMEOUT_S`)."""
    try:
        from distributed import Client
    except ImportError as exc:
        raise ValueError(
            "--scheduler needs Dask's distributed package: pip install 'armbench[dist]'"
        ) from exc
    try:
        client = Client(address, timeout=10)
    except OSError as exc:
        raise ValueError(f"cannot reach the Dask scheduler at {address!r}: {exc}") from exc
    try:
        timeout = NO_WORKER_TIMEOUT_S if no_worker_timeout_s is None else no_worker_timeout_s
        yield WatchedExecutor(client.get_executor(pure=False), client, address, timeout)
    finally:
        client.close()
