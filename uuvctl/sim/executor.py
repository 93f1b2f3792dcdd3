"""Where the units of robust tuning run: in this process, or on Dask.

Both map a function over units and return the results in the units' order,
so the caller's result does not depend on where they ran. Dask is imported
only when a cluster is asked for: tuning in one process needs no Dask.
"""

from __future__ import annotations

from typing import Callable, Sequence

RETRIES = 3  # a unit whose worker died is run again, elsewhere, up to this many times


class InProcess:
    """Runs every unit here, one after the other."""

    description = "in this process"

    def map(self, fn: Callable, items: Sequence) -> list:
        return [fn(item) for item in items]

    def close(self) -> None:
        pass


class DaskCluster:
    """Runs units on a Dask cluster: an existing one (``scheduler``, e.g.
    ``tcp://host:8786``) or a ``LocalCluster`` of ``workers`` processes of
    one thread each (the kernel is single-threaded; processes avoid the GIL).
    A worker that dies is replaced (LocalCluster's nanny) and its units are
    run again, by the scheduler's retries."""

    def __init__(self, workers: int | None = None, scheduler: str | None = None):
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise RuntimeError("Dask is not installed: pip install 'uuvctl[cluster]' "
                               "(or run without --workers/--scheduler, in one process)") from None
        self.cluster = None
        if scheduler is not None:
            self.client = Client(scheduler, timeout="10s")
            self.description = f"on the Dask cluster at {scheduler}"
        else:
            self.cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                        dashboard_address=":0")
            self.client = Client(self.cluster)
            self.description = f"on a local Dask cluster of {workers} worker process{'es' if workers != 1 else ''}"
        try:
            import bokeh  # noqa: F401 - Dask's dashboard needs it
        except ImportError:
            link = None
        else:
            link = self.client.dashboard_link
        if link:
            self.description += f" (dashboard {link})"

    def map(self, fn: Callable, items: Sequence) -> list:
        futures = self.client.map(fn, list(items), pure=False, retries=RETRIES)
        return self.client.gather(futures)

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()
