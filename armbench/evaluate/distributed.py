"""Running evaluation units on an existing Dask ``distributed`` cluster (optional extra).

``armbench evaluate --scheduler tcp://host:8786`` (or ``evaluate(..., scheduler=...)``)
submits every unit to the cluster through its ``concurrent.futures`` executor; results come back
to this process, which writes them exactly as a local run does (atomic per unit, resumable,
the same numbers). Workers need armbench installed in the same version.
"""

from __future__ import annotations

from collections.abc import Iterator
from concurrent.futures import Executor
from contextlib import contextmanager


@contextmanager
def dask_executor(address: str) -> Iterator[Executor]:
    """A ``concurrent.futures`` executor on the Dask scheduler at ``address``."""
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
        yield client.get_executor(pure=False)
    finally:
        client.close()
