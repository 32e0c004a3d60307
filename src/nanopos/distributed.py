"""A dask.distributed client for sweeps and Monte Carlo runs: an existing one, a scheduler's, or local."""

from __future__ import annotations

from contextlib import contextmanager

from nanopos.errors import NanoposError


@contextmanager
def dask_client(scheduler: str | None = None, workers: int = 2, processes: bool = True, client=None,
                connect_timeout: str = "10s"):
    """Yield ``client`` if given, else a client of ``scheduler`` (an address), else of a
    :class:`~dask.distributed.LocalCluster` of ``workers`` single-threaded workers; what this
    opens it also closes.  A scheduler that cannot be reached is one-line :class:`NanoposError`.

    Parameters
    ----------
    scheduler : str or None, default None
        Address of a running dask scheduler; None (or empty) starts a local cluster.
    workers : int, default 2
        Number of single-threaded workers of the local cluster (used only without ``scheduler``
        and ``client``); must be >= 1.
    processes : bool, default True
        Whether the local cluster's workers are processes (True) or threads.
    client : dask.distributed.Client, optional
        An existing client: yielded as it is and not closed here.
    connect_timeout : str, default "10s"
        Timeout for connecting to ``scheduler``, as dask accepts it (e.g. ``"10s"``).

    Yields
    ------
    dask.distributed.Client
        The client; one this function opened (and its local cluster) is closed on exit.

    Raises
    ------
    NanoposError
        If ``scheduler`` cannot be reached or ``workers`` < 1 for a local cluster.
    """
    from dask.distributed import Client, LocalCluster

    if client is not None:
        yield client
        return
    cluster = None
    if scheduler:
        try:
            client = Client(scheduler, timeout=connect_timeout)
        except Exception as exc:  # noqa: BLE001 - report the address, not a traceback
            raise NanoposError(f"cannot connect to dask scheduler '{scheduler}': {exc}") from None
    else:
        if int(workers) < 1:
            raise NanoposError("--workers must be >= 1 for a local cluster (0 runs without dask)")
        cluster = LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=processes,
                               dashboard_address=None)
        client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
