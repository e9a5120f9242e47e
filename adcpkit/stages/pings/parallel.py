"""The chunks of a cruise on dask workers (the same result as the serial run)."""

from __future__ import annotations

from adcpkit.stages.pings._helpers import PingAverageError
from adcpkit.stages.pings.chunk import ChunkResult, average_chunk
from adcpkit.stages.pings.options import AverageOptions
from adcpkit.stages.pings.plan import LogSpan

__all__ = ["run_on_dask"]


def run_on_dask(jobs: list[tuple], logs: list[LogSpan], opts: AverageOptions, workers: int,
                scheduler: str | None, progress: bool) -> list[ChunkResult]:
    """Average the chunks on dask workers.

    Parameters
    ----------
    jobs : list of (files, own_files, lo, hi)
        The chunks (:func:`~adcpkit.stages.pings.plan.plan_chunks`).
    logs : list of LogSpan
        All the logs of the cruise.
    opts : AverageOptions
        The options of the run.
    workers : int
        Dask workers (processes or threads), workers.
    scheduler : str or None
        "processes" (default), "threads", "synchronous" or the address of a dask.distributed
        scheduler.
    progress : bool
        Show dask's progress bar.

    Returns
    -------
    list of ChunkResult
        In chunk order.
    """
    try:
        import dask
    except ImportError:
        raise PingAverageError("workers > 1 or a scheduler needs dask: pip install 'adcpkit[dask]'") from None
    tasks = [dask.delayed(average_chunk, pure=False)(f, own, logs, lo, hi, opts) for f, own, lo, hi in jobs]
    if scheduler not in (None, "processes", "threads", "synchronous", "sync", "single-threaded"):
        try:
            from distributed import Client
        except ImportError:
            raise PingAverageError("a scheduler address needs dask.distributed: pip install 'adcpkit[dask]'") from None
        with Client(scheduler) as client:
            return list(dask.compute(*tasks, scheduler=client))
    sched = scheduler or "processes"
    kw = {"num_workers": workers} if sched in ("processes", "threads") else {}
    if progress:
        from dask.diagnostics import ProgressBar
        with ProgressBar():
            return list(dask.compute(*tasks, scheduler=sched, **kw))
    return list(dask.compute(*tasks, scheduler=sched, **kw))
