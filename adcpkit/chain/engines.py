"""The engines that execute a chain's notebooks: one kernel for the chain, or papermill.

:func:`execute_kernel` (``engine: kernel``, the default) runs every notebook of the chain in one
kernel (:class:`ChainKernel`, nbclient), with the user namespace reset between notebooks (``%reset
-f``, pyplot figures closed, the working folder and figure formats set again), which saves a
kernel start and the imports of numpy, xarray, matplotlib and adcpkit per notebook; a batch
worker keeps its kernel for all its cruises (:func:`worker_kernel`). :func:`execute_papermill`
(``engine: papermill``) runs one papermill kernel per notebook.

Both keep papermill's semantics: the parameters cell of each notebook is followed by an injected
cell with the run's values (:func:`inject_parameters`), the executed notebook is saved in
``<run_dir>/notebooks/``, a failing one is kept there with papermill's markers
(:func:`mark_failure`) and the run stops with :class:`RunError`; a Ctrl-C stops it with
:class:`RunInterrupted` (:class:`SigintSeen`). The configuration ``cfg`` is a
:class:`adcpkit.chain.runner.RunConfig`.
"""

from __future__ import annotations

import os
import time
from functools import partial
from pathlib import Path

from adcpkit.chain.checks import declared_parameters
from adcpkit.chain.guards import Writing, keep_notebook, kernel_log_in, os_reason
from adcpkit.chain.manifest import write_text_atomically

__all__ = ["RunError", "RunInterrupted", "SigintSeen", "interrupted_error", "parameters_for", "inject_parameters",
           "mark_failure", "quiet_orphan_polls", "ChainKernel", "worker_kernel", "base_kernel_env", "execute_kernel", "execute_papermill",
           "note_current", "side_by_side_steps", "run_pair", "usable_cpus", "cpu_to_spare"]


class RunError(RuntimeError):
    """A run could not complete; ``str(err)`` is a one-line reason."""


class RunInterrupted(KeyboardInterrupt):
    """A run stopped by Ctrl-C (SIGINT); ``str(err)`` says where, and that the folder reruns
    without ``--overwrite``."""


class SigintSeen:
    """Within the block, note a Ctrl-C (SIGINT), so that the runner names the interruption.

    A Ctrl-C does not reach the runner as a KeyboardInterrupt while a notebook runs: nbclient
    (and papermill through it) puts its own SIGINT handler on the asyncio loop, which shuts the
    kernel down (the kernel runs in a session of its own), and the runner then sees a dead
    kernel. So the loop's SIGINT callbacks are wrapped to note the signal first (asyncio's
    ``add_signal_handler`` for the duration of the block), and the Python-level handler notes
    it between notebooks. Only in the main thread (signal handlers live there); a no-op
    elsewhere.
    """

    seen = False

    def __enter__(self):
        import asyncio
        import signal
        import threading

        type(self).seen = False
        self.previous = self.loop_cls = None
        if threading.current_thread() is not threading.main_thread():
            return self
        self.previous = signal.getsignal(signal.SIGINT)

        def note(signum, frame):
            type(self).seen = True
            if callable(self.previous):
                self.previous(signum, frame)
            else:
                raise KeyboardInterrupt

        signal.signal(signal.SIGINT, note)
        loop_cls = getattr(asyncio, "SelectorEventLoop", None)
        if loop_cls is not None and hasattr(loop_cls, "add_signal_handler"):
            self.loop_cls, self.add = loop_cls, loop_cls.add_signal_handler
            add = self.add

            def add_noting(loop, sig, callback, *args):
                if sig == signal.SIGINT:
                    def noted(*a):
                        type(self).seen = True
                        return callback(*a)
                    return add(loop, sig, noted, *args)
                return add(loop, sig, callback, *args)

            loop_cls.add_signal_handler = add_noting
        return self

    def __exit__(self, *exc):
        import signal

        if self.loop_cls is not None:
            self.loop_cls.add_signal_handler = self.add
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)
        return False


def interrupted_error(cfg, name: str, dst: Path) -> RunInterrupted:
    return RunInterrupted(f"during notebook {name} (Ctrl-C); executed notebook kept at {dst}; the run "
                          f"folder {cfg.run_dir} is marked INCOMPLETE: run the same command again to "
                          "start over (no --overwrite needed)")


def parameters_for(cfg, name: str) -> dict:
    """The values injected into a notebook: what the configuration sets, plus cruise and run_dir."""
    declared = declared_parameters(cfg.notebook_dir / f"{name}.ipynb")
    params = {k: v for k, v in cfg.parameters.items() if k in declared}
    params.update(cfg.notebook_parameters.get(name, {}))
    if "cruise" in declared:
        params["cruise"] = cfg.cruise
    if "run_dir" in declared:
        params["run_dir"] = str(cfg.run_dir)
    return params


def inject_parameters(nb, params: dict):
    """Papermill's parameter injection: a cell tagged ``injected-parameters`` after the
    ``parameters`` cell (replacing an earlier injected cell)."""
    import nbformat

    lines = ["# Parameters"] + [f"{k} = {v!r}" for k, v in params.items()]
    cell = nbformat.v4.new_code_cell("\n".join(lines) + "\n")
    cell.metadata["tags"] = ["injected-parameters"]
    cells = [c for c in nb.cells if "injected-parameters" not in c.metadata.get("tags", [])]
    idx = next((i + 1 for i, c in enumerate(cells) if "parameters" in c.metadata.get("tags", [])), 0)
    nb.cells = cells[:idx] + [cell] + cells[idx:]
    nb.metadata["papermill"] = {"parameters": params, "engine": "adcpkit-kernel"}
    return nb


def mark_failure(nb, cell_index: int):
    """Papermill's markers: a note at the top and just before the cell that failed."""
    import nbformat

    top = nbformat.v4.new_markdown_cell(
        '<span style="color:red; font-family:Helvetica Neue, Helvetica, Arial, sans-serif; font-size:2em;">'
        "An Exception was encountered at '<a href=\"#papermill-error-cell\">In [%s]</a>'.</span>"
        % (nb.cells[cell_index].get("execution_count") or ""))
    here = nbformat.v4.new_markdown_cell(
        '<span id="papermill-error-cell" style="color:red; font-family:Helvetica Neue, Helvetica, '
        'Arial, sans-serif; font-size:2em;">Execution using papermill encountered an exception here '
        "and stopped:</span>")
    top.metadata["tags"] = here.metadata["tags"] = ["papermill-error-cell-tag"]
    nb.cells = [top] + nb.cells[:cell_index] + [here] + nb.cells[cell_index:]
    return nb


_RESET = ("get_ipython().run_line_magic('reset', '-f')\n"
          "import os as _os, matplotlib.pyplot as _plt\n"
          "_plt.close('all'); _os.chdir({cwd!r}); _os.environ['ADCPKIT_FIGURE_FORMATS'] = {formats!r}\n"
          "del _os, _plt\n")


def quiet_orphan_polls(loop) -> None:
    """Keep asyncio from printing nbclient's orphaned kernel-alive poll on the terminal.

    On a Ctrl-C, nbclient's own SIGINT handler cleans up the client of the cell being executed
    (its kernel client set to None) while that cell's ``_async_poll_kernel_alive`` task is still
    waiting; the task then fails on ``assert self.kc is not None``, and when it is garbage-
    collected asyncio logs "Task exception was never retrieved" with a traceback, after the
    runner's one line. Under papermill the same interruption leaves the cell's own
    ``async_execute_cell`` task failed with ``DeadKernelError`` (its kernel was shut down by the
    signal). Those two failures, and only after a Ctrl-C (:class:`SigintSeen`) for the second,
    are dropped by the handler set on `loop` (once; any handler set before is called for
    everything else)."""
    if getattr(loop, "_adcpkit_quiet_polls", False):
        return
    before = loop.get_exception_handler()

    def handler(lp, context):
        task = context.get("task") or context.get("future")
        coro = task.get_coro() if hasattr(task, "get_coro") else None
        name, exc = getattr(coro, "__qualname__", ""), context.get("exception")
        if isinstance(exc, AssertionError) and name.endswith("._async_poll_kernel_alive"):
            return
        if SigintSeen.seen and type(exc).__name__ == "DeadKernelError" and name.endswith(".async_execute_cell"):
            return
        if before is not None:
            before(lp, context)
        else:
            lp.default_exception_handler(context)

    loop.set_exception_handler(handler)
    loop._adcpkit_quiet_polls = True


class ChainKernel:
    """One kernel (nbclient) for a whole chain, or for every chain of a batch worker; the user
    namespace is reset before each notebook. The kernel's own stderr (e.g. jupyter_client's
    "running over TCP without encryption" warning) goes to a log file, not to the terminal.

    Parameters
    ----------
    log_path : path-like or None
        The kernel's log; None: a file of a temporary folder (removed by :meth:`close`), for a
        kernel started before its run folder is prepared (:func:`copy_log` copies it there).
    env : dict
        The kernel's environment variables.
    warm_up : str or None, keyword-only
        The code the kernel runs as soon as it starts (:mod:`adcpkit.chain.warm_up`: the
        imports of the notebooks it will run); None: those of the package's chain.
    nice : int, keyword-only
        Niceness the kernel process adds to the runner's (:func:`os.nice`, at its launch; default
        0): the second kernel of notebooks run side by side starts and warms up on a CPU to
        spare, not at the expense of the first kernel's notebook.
    """

    def __init__(self, log_path: Path | None, env: dict, *, warm_up: str | None = None, nice: int = 0):
        self.temporary = log_path is None
        if self.temporary:
            import tempfile

            log_path = Path(tempfile.mkdtemp(prefix="adcpkit-kernel-")) / "kernel.log"
        self.log_path, self.env = Path(log_path), env
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self.log_path.touch()  # the log an error line points to exists from the start
        self.first = None
        self.warm_up = None
        if warm_up is None:
            from adcpkit.chain.warm_up import warm_up_for_config

            warm_up = warm_up_for_config({}, Path.cwd())
        self.warm_up_code, self.nice = warm_up, int(nice)
        self.cwd, self.timeout, self.formats = Path.cwd(), 900.0, "png"

    def start_run(self, cwd: Path, timeout: float, formats: str) -> None:
        """Set the run folder (the kernel's working folder), cell timeout and figure formats."""
        self.cwd, self.timeout, self.formats = Path(cwd), timeout, formats
        self.env = dict(self.env, ADCPKIT_FIGURE_FORMATS=formats)

    def start(self) -> None:
        """Start the kernel and send it its warm-up code, without waiting for either: the kernel
        starts and imports on a CPU of its own while the runner goes on (:meth:`run` waits for
        the warm-up to end before the first notebook). A no-op once started."""
        if self.first is not None:
            return
        from jupyter_client.manager import AsyncKernelManager  # nbclient's kernel manager
        from jupyter_core.utils import ensure_event_loop, run_sync

        # the kernel is launched before nbformat and nbclient are imported: importing nbformat
        # takes ~1.8 s (jsonschema's format checkers), which now overlaps the kernel's own start
        km = AsyncKernelManager(kernel_name="python3")
        launch = {"preexec_fn": partial(os.nice, self.nice)} if self.nice else {}  # Popen's, in the child
        with open(self.log_path, "ab") as log:
            run_sync(km.start_kernel)(extra_arguments=[], env=self.env, stdout=log, stderr=log, cwd=str(self.cwd),
                                      **launch)
        import nbformat
        from nbclient import NotebookClient

        client = NotebookClient(nbformat.v4.new_notebook(), km=km, timeout=self.timeout, kernel_name="python3",
                                resources={"metadata": {"path": str(self.cwd)}})
        client.kc = km.client()
        client.kc.start_channels()
        quiet_orphan_polls(ensure_event_loop())  # the loop nbclient runs on in this thread
        client.kc.allow_stdin = False
        self.first = client
        self.warm_up = client.kc.execute(self.warm_up_code, silent=True, store_history=False)

    def run(self, nb, *, reset: bool = True):
        """Execute `nb` (in place; also returned), after the namespace reset (`reset`: the user
        namespace emptied, pyplot's figures closed, the working folder and figure formats of
        :meth:`start_run` set)."""
        import nbformat

        self.start()
        if self.warm_up is not None:  # its failure (an import error) is the first notebook's to show
            msg_id, self.warm_up = self.warm_up, None
            self.first.timeout = self.timeout
            self.first.wait_for_reply(msg_id)
        if reset:
            code = _RESET.format(cwd=str(self.cwd), formats=self.formats)
            self._run(nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(code)]))
        return self._run(nb)

    def _run(self, nb):
        client = self._client(nb)
        client.execute(cleanup_kc=False)
        return client.nb

    async def async_warm_up(self) -> None:
        """Wait for the kernel's warm-up (:meth:`start`) to end, as a coroutine."""
        self.start()
        if self.warm_up is not None:
            self.first.timeout = self.timeout
            await self.first.async_wait_for_reply(self.warm_up)
            self.warm_up = None

    async def async_run(self, nb, *, reset: bool = True):
        """:meth:`run` as a coroutine, on the event loop of the thread that started the kernel
        (:meth:`start`): two kernels run two notebooks at once on one loop
        (:func:`run_pair`)."""
        import nbformat

        await self.async_warm_up()
        if reset:
            code = _RESET.format(cwd=str(self.cwd), formats=self.formats)
            await self._client(nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(code)])).async_execute(
                cleanup_kc=False)
        client = self._client(nb)
        await client.async_execute(cleanup_kc=False)
        return client.nb

    def _client(self, nb):
        from nbclient import NotebookClient

        client = NotebookClient(nb, km=self.first.km, timeout=self.timeout, kernel_name="python3",
                                resources={"metadata": {"path": str(self.cwd)}})
        client.kc = self.first.kc
        return client

    def close(self):
        """Stop the kernel at once (its state is the run's no more: the executed notebooks are
        saved): a graceful shutdown waits a second or more for a kernel that holds a chain's
        imports and data to exit. A temporary log goes with it."""
        if self.first is not None and self.first.km is not None:
            try:
                self.first.shutdown_kernel = "immediate"
                self.first._cleanup_kernel()
            except Exception:  # noqa: BLE001 - best effort at shutdown
                pass
        self.first = self.warm_up = None
        if self.temporary:
            import shutil

            shutil.rmtree(self.log_path.parent, ignore_errors=True)


_WORKER_KERNEL: ChainKernel | None = None
#: Niceness of the second kernel of notebooks run side by side (:func:`execute_kernel`).
SECOND_KERNEL_NICE = 5


def worker_kernel(warm_up: str | None = None) -> ChainKernel:
    """The kernel a batch worker process keeps for all its cruises (shut down when the worker
    exits), with its log in a temporary folder removed then (a failed cruise's run folder has a
    copy); `warm_up` (:class:`ChainKernel`) is its first cruise's."""
    global _WORKER_KERNEL
    if _WORKER_KERNEL is None:
        from multiprocessing import util

        _WORKER_KERNEL = ChainKernel(None, base_kernel_env(), warm_up=warm_up)
        util.Finalize(_WORKER_KERNEL, _WORKER_KERNEL.close, exitpriority=10)
    return _WORKER_KERNEL


def base_kernel_env() -> dict:
    env = dict(os.environ)
    env.setdefault("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    return env


def side_by_side_steps(notebooks, pairs=None) -> list[tuple[str, ...]]:
    """The chain as steps: one notebook each, or two that run side by side.

    Parameters
    ----------
    notebooks : sequence of str
        The chain, in order.
    pairs : sequence of (str, str), optional
        Notebooks that may run side by side when they come one after the other (default:
        :data:`adcpkit.chain.config.SIDE_BY_SIDE`).

    Returns
    -------
    list of tuple of str
        The steps in order; every notebook in exactly one.
    """
    from adcpkit.chain.config import SIDE_BY_SIDE

    pairs = {tuple(p) for p in (SIDE_BY_SIDE if pairs is None else pairs)}
    steps: list[tuple[str, ...]] = []
    for name in notebooks:
        if steps and len(steps[-1]) == 1 and (steps[-1][0], name) in pairs:
            steps[-1] = (steps[-1][0], name)
        else:
            steps.append((name,))
    return steps


def usable_cpus() -> int:
    """CPUs this process may run on (its affinity where the system says; else all)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def cpu_to_spare() -> bool:
    """Whether a second kernel would find a CPU of its own: two CPUs or more, and the 1-minute
    load average (runnable processes) below their number (a shared or busy machine, a test
    suite on every CPU: no; the notebooks then run one after the other, at no extra CPU)."""
    cpus = usable_cpus()
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):  # pragma: no cover - not Unix
        load = 0.0
    return cpus >= 2 and load < cpus


def run_pair(first: ChainKernel, second: ChainKernel, nbs) -> list[tuple[BaseException | None, float, ChainKernel]]:
    """Execute two notebooks side by side if the second kernel is ready in time, on this
    thread's event loop; else one after the other in the first kernel.

    ``nbs[0]`` starts at once in `first`. ``nbs[1]`` starts in `second` as soon as that kernel
    has started and imported (its warm-up), while ``nbs[0]`` runs; when ``nbs[0]`` ends first
    (a machine with no CPU to spare: the second kernel warms up at a lower priority) ``nbs[1]``
    runs in `first` after it, unless ``nbs[0]`` failed (as one after the other). A notebook that
    fails does not stop the other, whose outputs are then complete; after a Ctrl-C
    (:class:`SigintSeen`, or a KeyboardInterrupt here) those running are cancelled at once.

    Parameters
    ----------
    first, second : ChainKernel
        Kernels started in this thread (:meth:`ChainKernel.start`); `first` warmed up.
    nbs : sequence of two nbformat.NotebookNode
        Executed in place, each after the namespace reset.

    Returns
    -------
    list of (BaseException or None, float, ChainKernel)
        For each notebook run, in the order of `nbs` (one item only when ``nbs[0]`` failed and
        ``nbs[1]`` never ran): what it raised (KeyboardInterrupt for one cancelled after a
        Ctrl-C; None when it ran to its end), its wall time (s, to its end or the
        cancellation) and the kernel it ran in.
    """
    import asyncio

    from jupyter_core.utils import ensure_event_loop

    loop = ensure_event_loop()
    started: dict[int, float] = {}
    ended: dict[int, float] = {}
    tasks: dict[int, asyncio.Task] = {}
    kernels = {0: first}

    async def one(i, kernel, nb):
        started[i] = time.perf_counter()
        try:
            await kernel.async_run(nb, reset=True)
        finally:
            ended[i] = time.perf_counter()

    async def until(waited, *, any_one: bool):
        pending = set(waited)
        while pending:
            done, pending = await asyncio.wait(pending, timeout=0.2, return_when=asyncio.FIRST_COMPLETED)
            if SigintSeen.seen:
                raise KeyboardInterrupt
            if any_one and done:
                return

    async def schedule():
        tasks[0] = loop.create_task(one(0, first, nbs[0]))
        ready = loop.create_task(second.async_warm_up())
        await until([tasks[0], ready], any_one=True)
        if ready.done() and ready.exception() is None:
            kernels[1] = second
        else:
            ready.cancel()
            await until([tasks[0]], any_one=False)
            if tasks[0].exception() is not None:
                return
            kernels[1] = first
        tasks[1] = loop.create_task(one(1, kernels[1], nbs[1]))
        await until(tasks.values(), any_one=False)

    main = loop.create_task(schedule())
    try:
        loop.run_until_complete(main)
    except KeyboardInterrupt:  # a Ctrl-C (until's, or the signal's own)
        pass
    if not main.done() or main.cancelled() or main.exception() is not None:  # stop what still runs
        stop = [main, *tasks.values()]  # the schedule too: it starts no notebook any more
        for t in stop:
            t.cancel()
        loop.run_until_complete(asyncio.wait(stop))
        # nbclient's own SIGINT handler shuts its kernel down in a task of its own: let it end
        # before the kernels are closed (two shutdowns of one kernel at once fail, and asyncio
        # prints that task's error on the terminal)
        cleanups = [t for t in asyncio.all_tasks(loop) if not t.done()
                    and getattr(t.get_coro(), "__qualname__", "").endswith("._async_cleanup_kernel")]
        if cleanups:
            loop.run_until_complete(asyncio.wait(cleanups, timeout=10))
    now = time.perf_counter()
    return [(KeyboardInterrupt() if t.cancelled() else t.exception(),
             ended.get(i, now) - started.get(i, now), kernels[i]) for i, t in sorted(tasks.items())]


def _notebook_for(cfg, name: str):
    """The notebook `name` of the chain read, its parameters injected."""
    import nbformat

    return inject_parameters(nbformat.read(str(cfg.notebook_dir / f"{name}.ipynb"), as_version=4),
                             parameters_for(cfg, name))


def _failure(cfg, run_dir: Path, name: str, nb, dst: Path, err: BaseException, kernel: ChainKernel, *,
             log_name: str = "kernel.log") -> BaseException | None:
    """The one-line error of notebook `name` that raised `err` (RunError or RunInterrupted; None:
    not a notebook's failure, `err` is the caller's to raise), the notebook kept at `dst`."""
    import nbformat
    from nbclient.exceptions import CellExecutionError, CellTimeoutError, DeadKernelError

    if isinstance(err, KeyboardInterrupt):
        nbformat.write(nb, str(dst))
        return interrupted_error(cfg, name, dst)
    if isinstance(err, CellExecutionError):
        if err.ename == "KeyboardInterrupt" or SigintSeen.seen:
            nbformat.write(nb, str(dst))
            return interrupted_error(cfg, name, dst)
        idx = next((j for j, c in enumerate(nb.cells) if c.cell_type == "code" and any(
            o.get("output_type") == "error" for o in c.get("outputs", []))), None)
        count = nb.cells[idx].get("execution_count") if idx is not None else "?"
        if idx is not None:
            mark_failure(nb, idx)
        kept = keep_notebook(nb, dst)
        first = str(err.evalue).strip().splitlines()[0] if err.evalue else ""
        return RunError(f"{cfg.cruise_id}: notebook {name} failed in cell {count} "
                        f"({err.ename}: {first}); {kept}")
    if isinstance(err, (CellTimeoutError, DeadKernelError, RuntimeError, TimeoutError)):
        kept = keep_notebook(nb, dst)
        if SigintSeen.seen:  # the Ctrl-C reached the kernel first and it died
            return interrupted_error(cfg, name, dst)
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        return RunError(f"{cfg.cruise_id}: notebook {name} did not complete "
                        f"({type(err).__name__}: {first}); {kept}, "
                        f"kernel log {kernel_log_in(run_dir, kernel.log_path, name=log_name)}")
    return None


def _save_executed(cfg, name: str, nb, dst: Path) -> None:
    import nbformat

    with Writing(cfg, f"notebook {name} (saving the executed notebook)", dst):
        nbformat.write(nb, str(dst))


def _run_step(cfg, run_dir: Path, name: str, kernel: ChainKernel, timings: dict, progress: bool) -> None:
    """Notebook `name` in `kernel`, saved in ``notebooks/``; its wall time in `timings`, s."""
    with Writing(cfg, f"notebook {name} (its start)"):
        note_current(run_dir, name)
    dst = run_dir / "notebooks" / f"{name}.ipynb"
    nb = _notebook_for(cfg, name)
    t1 = time.perf_counter()
    try:
        kernel.run(nb, reset=True)
    except BaseException as err:  # noqa: BLE001 - _failure names it, or it is raised as it is
        failure = _failure(cfg, run_dir, name, nb, dst, err, kernel)
        if failure is None:
            raise
        raise failure from None
    _save_executed(cfg, name, nb, dst)
    timings[name] = round(time.perf_counter() - t1, 2)
    if progress:
        print(f"  {name}: {timings[name]:.1f} s", flush=True)


def _run_pair(cfg, run_dir: Path, names: tuple[str, str], kernels: tuple[ChainKernel, ChainKernel], timings: dict,
              progress: bool) -> None:
    """The pair of notebooks `names` (chain order) side by side (:func:`run_pair`): the second
    (03, the longer on p10) at once in ``kernels[0]``, warm and with the cruise files of 01 in
    its read cache; the first (02) in ``kernels[1]`` as soon as it is ready (else after the
    other in ``kernels[0]``). Each is saved in ``notebooks/`` when both have ended, the one that
    ran to its end with its outputs whatever the other did; the times go into `timings` in
    chain order, s. A failure raises the first one's line in chain order (the other's added:
    "; and ..."), a Ctrl-C :class:`RunInterrupted`."""
    with Writing(cfg, f"notebooks {' and '.join(names)} (their start)"):
        note_current(run_dir, *names)
    order = (1, 0)  # positions in `names` of what kernels[0] starts with and what follows
    nbs = {i: _notebook_for(cfg, names[i]) for i in order}
    ran = dict(zip(order, run_pair(kernels[0], kernels[1], [nbs[i] for i in order])))
    failures = []
    for i in sorted(ran):
        (err, seconds, kernel), name = ran[i], names[i]
        dst = run_dir / "notebooks" / f"{name}.ipynb"
        if err is None:
            _save_executed(cfg, name, nbs[i], dst)
            timings[name] = round(seconds, 2)
            if progress:
                how = "beside" if len(ran) == 2 and ran[0][2] is not ran[1][2] else "after"
                print(f"  {name}: {timings[name]:.1f} s ({how} {names[1 - i]})", flush=True)
            continue
        failure = _failure(cfg, run_dir, name, nbs[i], dst, err, kernel,
                           log_name="kernel.log" if kernel is kernels[0] else "kernel-2.log")
        failures.append(failure if failure is not None else err)
    if not failures:
        return
    stop = next((f for f in failures if isinstance(f, KeyboardInterrupt)), None)
    if stop is not None:
        raise stop from None
    if len(failures) == 2 and all(isinstance(f, RunError) for f in failures):
        raise RunError(f"{failures[0]}; and {failures[1]}") from None
    raise failures[0] from None


def execute_kernel(cfg, run_dir: Path, progress: bool, kernel: ChainKernel | None = None, *,
                   shared: bool | None = None, side_by_side: bool | None = None) -> dict:
    """Run the chain's notebooks in one kernel (two notebooks side by side in two); return
    each notebook's wall time, s.

    Notebooks that may run side by side (:data:`adcpkit.chain.config.SIDE_BY_SIDE`: 02 and 03)
    run at once, the second in a kernel of its own, started at the beginning of the chain (it
    starts and imports while the first kernel runs notebook 01, on the second CPU) and stopped
    after its notebook: on p10 that saves the time of the shorter of the two. The executed
    notebooks, the run folder's files and its manifest are those of the notebooks run one
    after the other.

    Parameters
    ----------
    cfg : RunConfig
        The run's configuration.
    run_dir : pathlib.Path
        The run folder (prepared: ``notebooks/`` exists).
    progress : bool
        Print each notebook's time.
    kernel : ChainKernel, optional
        A kernel to use (started or not); default: a new one logging to
        ``notebooks/kernel.log``.
    shared : bool, keyword-only
        Keep `kernel` running after a good run, for the next cruise (default: when a kernel is
        given); a kernel not shared is closed, its log copied into the run folder.
    side_by_side : bool, keyword-only
        Run :data:`~adcpkit.chain.config.SIDE_BY_SIDE` notebooks side by side (default: for a
        kernel not shared, with a CPU to spare, :func:`cpu_to_spare`; a batch worker's, shared,
        runs its notebooks one after the other: the batch has a worker per CPU already).

    Raises
    ------
    RunError
        A notebook failed or did not complete (one line; the notebook kept).
    RunInterrupted
        A Ctrl-C.
    """
    from adcpkit.chain.warm_up import warm_up_for_run

    timings = {}
    shared = kernel is not None if shared is None else shared
    if kernel is None:
        kernel = ChainKernel(run_dir / "notebooks" / "kernel.log", base_kernel_env(), warm_up=warm_up_for_run(cfg))
    formats = ",".join(cfg.figure_formats)
    kernel.start_run(run_dir, cfg.cell_timeout_s, formats)
    if side_by_side is None:
        side_by_side = not shared and cpu_to_spare()
    steps = side_by_side_steps(cfg.notebooks) if side_by_side else [(n,) for n in cfg.notebooks]
    second = None
    ok = False
    try:
        if any(len(s) == 2 for s in steps):
            second = ChainKernel(None, base_kernel_env(), warm_up=warm_up_for_run(cfg, stage_imports=True),
                                 nice=SECOND_KERNEL_NICE)
            second.start_run(run_dir, cfg.cell_timeout_s, formats)
            second.start()
        for step in steps:
            if len(step) == 1:
                _run_step(cfg, run_dir, step[0], kernel, timings, progress)
            else:
                try:
                    _run_pair(cfg, run_dir, step, (kernel, second), timings, progress)
                finally:
                    kernel_log_in(run_dir, second.log_path, name="kernel-2.log")
                    second.close()
                    second = None
        ok = True
    finally:
        if second is not None:  # a failure before its notebook ran
            second.close()
        if not shared or not ok:  # a failed run never hands its kernel to the next cruise
            if kernel.temporary and not shared:
                kernel_log_in(run_dir, kernel.log_path)
            kernel.close()
    return timings


def execute_papermill(cfg, run_dir: Path, progress: bool) -> dict:

    timings = {}
    before = os.environ.get("ADCPKIT_FIGURE_FORMATS")
    os.environ["ADCPKIT_FIGURE_FORMATS"] = ",".join(cfg.figure_formats)
    try:
        _papermill_chain(cfg, run_dir, progress, timings)
    finally:
        if before is None:
            os.environ.pop("ADCPKIT_FIGURE_FORMATS", None)
        else:
            os.environ["ADCPKIT_FIGURE_FORMATS"] = before
    return timings


def _papermill_chain(cfg, run_dir: Path, progress: bool, timings: dict) -> None:
    import papermill as pm
    from jupyter_core.utils import ensure_event_loop

    quiet_orphan_polls(ensure_event_loop())  # the loop papermill's nbclient runs on

    for name in cfg.notebooks:
        with Writing(cfg, f"notebook {name} (its start)"):
            note_current(run_dir, name)
        src = cfg.notebook_dir / f"{name}.ipynb"
        dst = run_dir / "notebooks" / f"{name}.ipynb"
        t1 = time.perf_counter()
        try:
            pm.execute_notebook(str(src), str(dst), parameters=parameters_for(cfg, name),
                                execution_timeout=cfg.cell_timeout_s, progress_bar=progress,
                                cwd=str(run_dir), kernel_name="python3")
        except KeyboardInterrupt:
            raise interrupted_error(cfg, name, dst) from None
        except pm.PapermillExecutionError as err:
            if err.ename == "KeyboardInterrupt" or SigintSeen.seen:
                raise interrupted_error(cfg, name, dst) from None
            reason = f"{err.ename}: {str(err.evalue).splitlines()[0] if err.evalue else ''}".strip()
            raise RunError(f"{cfg.cruise_id}: notebook {name} failed in cell {err.exec_count} "
                           f"({reason}); executed notebook kept at {dst}") from None
        except OSError as err:  # papermill writing the executed notebook: a full disk
            raise RunError(f"{cfg.cruise_id}: {os_reason(err)} in notebook {name}; the run stopped (free "
                           "space or fix the folder's permissions, then run again with --overwrite)") from None
        except Exception as err:  # timeouts, dead kernels
            if SigintSeen.seen:
                raise interrupted_error(cfg, name, dst) from None
            first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise RunError(f"{cfg.cruise_id}: notebook {name} did not complete ({type(err).__name__}: "
                           f"{first}); executed notebook kept at {dst}") from None
        timings[name] = round(time.perf_counter() - t1, 2)


def note_current(run_dir: Path, *names: str) -> None:
    """Record the notebook(s) being run in the incomplete marker (what an interrupted run
    reached): a line ``running notebook <name>`` each."""
    marker = run_dir / "INCOMPLETE"
    if marker.exists():
        text = marker.read_text().split("\nrunning notebook ")[0].rstrip("\n")
        running = "".join(f"\nrunning notebook {n}" for n in names)
        write_text_atomically(marker, f"{text}{running}\n")
