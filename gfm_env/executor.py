"""Executors: run a job's independent tasks in this process, in local processes, or on Ray.

Every job of the project (sweep topologies, calibration variants, oracle simulation
chunks, training runs, benchmark rollouts) is a list of independent tasks, each a
picklable tuple handed to a module-level function. A task carries everything it needs,
seeds included, and simulates a whole batch (one batched simulation or one vector env of
many events), so a remote call is worth its overhead. :meth:`Executor.map` returns the
results in task order whatever order they finish in, so a job's output does not depend
on the executor.

- :class:`LocalExecutor` (``--executor local``, the default): ``jobs=1`` runs the tasks in
  this process, one after another, with the compiled kernel's own threads; ``jobs > 1``
  runs them in that many spawned processes, one thread each. The workers die with their
  parent: on Linux the kernel kills a worker the moment its parent process ends
  (``PR_SET_PDEATHSIG``, kill -9 included), and every worker also watches its parent's
  pid and exits within half a second of it changing, so no worker of a killed job runs
  on or writes another file. A job interrupted by an exception (Ctrl-C included) cancels
  its queued tasks and terminates its workers instead of waiting for them.
- :class:`RayExecutor` (``--executor ray``): Ray tasks of one CPU each, on the cluster at
  ``address``, or on a local Ray it starts (and stops) when no address is given. A task
  whose worker dies is retried (``max_retries``); the tasks are pure functions of their
  input, so the retry gives the same result.

Ray is imported only when a :class:`RayExecutor` is made; ``import gfm_env`` never does.
"""

from __future__ import annotations

import ctypes
import logging
import multiprocessing
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any, Protocol, TypeVar

logger = logging.getLogger(__name__)

T = TypeVar("T")
R = TypeVar("R")

#: Executor names, as ``--executor`` takes them.
EXECUTORS = ("local", "ray")
#: Default retries of a Ray task whose worker process dies.
MAX_RETRIES = 3
#: Seconds to wait for a TCP connection to a given Ray address before calling it unreachable.
CONNECT_TIMEOUT = 5.0


class ClusterUnreachable(ValueError):
    """No Ray cluster answers at the address given (``"auto"`` with none running, say)."""


class Executor(Protocol):
    """Runs ``fn`` on each task; results in task order."""

    name: str
    workers: int

    def map(self, fn: Callable[[T], R], tasks: Iterable[T]) -> list[R]: ...

    def close(self, wait: bool = True) -> None: ...


#: Seconds between a worker's checks that its parent still lives.
PARENT_POLL_S = 0.5
_PR_SET_PDEATHSIG = 1


def die_with_parent(parent: int) -> None:
    """Make this process exit as soon as the process ``parent`` ends.

    On Linux the kernel sends SIGKILL the moment the parent dies (``prctl(PR_SET_PDEATHSIG)``);
    everywhere a daemon thread also polls the parent pid every :data:`PARENT_POLL_S` s, and
    the process exits at once if the parent is already gone when this is called.
    """
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
        except (OSError, AttributeError):  # pragma: no cover - no prctl: the watchdog alone
            pass
    if os.getppid() != parent:
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(PARENT_POLL_S)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="gfm_env-parent-watch", daemon=True).start()


def worker_init(parent: int | None = None) -> None:
    """One thread per worker process for the kernel, torch and BLAS: the processes are the
    parallelism; with ``parent`` (a pid) the worker dies with that process (:func:`die_with_parent`)."""
    if parent is not None:
        die_with_parent(parent)
    import numba
    from threadpoolctl import threadpool_limits

    numba.set_num_threads(1)
    threadpool_limits(limits=1)
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a dependency
        return
    torch.set_num_threads(1)


class _ClosedOnExit:
    """``with executor:`` closes it at the end of the block (at once, if the block raised)."""

    def close(self, wait: bool = True) -> None:
        raise NotImplementedError

    def __enter__(self: T) -> T:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        self.close(wait=exc_type is None)


class LocalExecutor(_ClosedOnExit):
    """Today's way: in this process (``jobs=1``) or in ``jobs`` spawned processes.

    The worker processes start on the first :meth:`map` that needs them and are kept
    for later calls until :meth:`close` (each pays the kernel's cached-compile load once).

    Raises:
        ValueError: ``jobs`` is not a positive integer.
    """

    name = "local"

    def __init__(self, jobs: int = 1):
        if isinstance(jobs, bool) or not (isinstance(jobs, int) and jobs > 0):
            raise ValueError(f"jobs must be a positive integer, got {jobs!r}")
        self.workers = jobs
        self._pool: ProcessPoolExecutor | None = None

    def map(self, fn: Callable[[T], R], tasks: Iterable[T]) -> list[R]:
        tasks = list(tasks)
        if self.workers == 1 or len(tasks) <= 1:
            return [fn(t) for t in tasks]
        if self._pool is None:
            self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=multiprocessing.get_context("spawn"),
                                             initializer=worker_init, initargs=(os.getpid(),))
        try:
            return list(self._pool.map(fn, tasks))
        except BaseException:  # a failed task or Ctrl-C: the other tasks of this job must not run on
            self.close(wait=False)
            raise

    def close(self, wait: bool = True) -> None:
        """Stop the worker processes: after their tasks (``wait``), or at once, queued tasks
        cancelled and running ones terminated."""
        if self._pool is None:
            return
        pool, self._pool = self._pool, None
        if wait:
            pool.shutdown()
            return
        processes = list(getattr(pool, "_processes", {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for p in processes:
            if p.is_alive():
                p.terminate()
        for p in processes:
            p.join(timeout=5)
            if p.is_alive():  # SIGTERM not taken within 5 s (on a loaded machine, a worker still loading): kill it
                p.kill()
                p.join(timeout=10)


def check_address(address: str, timeout: float = CONNECT_TIMEOUT) -> None:
    """Raise ValueError naming ``ray_address`` unless something listens at ``host:port``.

    ``"auto"`` (Ray's own lookup of a running local cluster) is passed through; a
    ``ray://host:port`` client address is checked at its host and port.
    """
    if address == "auto":
        return
    bare = address.split("://", 1)[-1]
    host, sep, port = bare.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise ValueError(f"ray_address must be 'host:port', 'ray://host:port' or 'auto', got {address!r}")
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as err:
        raise ValueError(f"ray_address {address!r} is unreachable ({err}); start the cluster "
                         "(ray start --head) or omit the address for a local Ray") from None


def _ray_call(fn: Callable[[T], R], task: T) -> R:
    """A task as a Ray worker runs it: one thread for kernel, torch and BLAS, then ``fn``."""
    if not os.environ.get("GFM_ENV_WORKER_READY"):
        worker_init()
        os.environ["GFM_ENV_WORKER_READY"] = "1"
    return fn(task)


class RayExecutor(_ClosedOnExit):
    """Ray tasks of one CPU each, retried when their worker dies.

    Args:
        address: A running cluster (``host:port``, ``ray://host:port`` or ``"auto"``);
            None starts a local Ray on this machine, stopped again by :meth:`close`.
        num_cpus: CPUs of the local Ray (default: all of this machine's); ignored with
            an address.
        max_retries: Retries of a task whose worker process dies.

    Raises:
        ValueError: ``address`` is malformed or nothing answers there; ``num_cpus`` or
            ``max_retries`` out of range.
        ImportError: Ray is not installed.
    """

    name = "ray"

    def __init__(self, address: str | None = None, num_cpus: int | None = None, max_retries: int = MAX_RETRIES):
        if num_cpus is not None and (isinstance(num_cpus, bool) or not (isinstance(num_cpus, int) and num_cpus > 0)):
            raise ValueError(f"num_cpus must be a positive integer or None, got {num_cpus!r}")
        if isinstance(max_retries, bool) or not (isinstance(max_retries, int) and max_retries >= 0):
            raise ValueError(f"max_retries must be an integer >= 0, got {max_retries!r}")
        if address is not None:
            check_address(address)
        try:
            import ray
        except ImportError as err:  # pragma: no cover - installed by scripts/setup.sh
            raise ImportError("the ray executor needs Ray: pip install 'gfm_env[ray]'") from err
        self._ray = ray
        self.max_retries = max_retries
        self._owned = False
        if not ray.is_initialized():
            env = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
            kwargs: dict[str, Any] = {"runtime_env": {"env_vars": env}, "log_to_driver": False,
                                      "logging_level": logging.WARNING}
            if address is None:
                kwargs.update(num_cpus=num_cpus or os.cpu_count() or 1, include_dashboard=False)
            try:
                ray.init(address=address, **kwargs)
            except ConnectionError as err:
                raise ClusterUnreachable(f"no Ray cluster answers at {address!r} ({err}); start one (ray start "
                                         "--head) or omit the address for a local Ray") from None
            self._owned = True
        self.workers = max(1, int(ray.cluster_resources().get("CPU", 1)))
        self._remote = ray.remote(num_cpus=1, max_retries=max_retries)(_ray_call)

    def map(self, fn: Callable[[T], R], tasks: Iterable[T]) -> list[R]:
        ray = self._ray
        fn_ref = ray.put(fn)
        refs = [self._remote.remote(fn_ref, t) for t in tasks]
        pending, t0 = list(refs), time.perf_counter()
        while pending:  # wait in completion order (for the log), return in task order
            done, pending = ray.wait(pending, num_returns=1)
            logger.debug("ray: %d/%d tasks done, %.1f s", len(refs) - len(pending), len(refs),
                         time.perf_counter() - t0)
        return ray.get(refs)

    def close(self, wait: bool = True) -> None:
        if self._owned and self._ray.is_initialized():
            self._ray.shutdown()
        self._owned = False


def make_executor(name: str = "local", *, jobs: int = 1, address: str | None = None,
                  num_cpus: int | None = None) -> LocalExecutor | RayExecutor:
    """The executor called ``name`` (:data:`EXECUTORS`).

    Raises:
        ValueError: Unknown ``name``, ``address`` with the local executor, or a bad
            argument of the executor.
    """
    if name == "local":
        if address is not None:
            raise ValueError("ray_address needs executor='ray'")
        return LocalExecutor(jobs)
    if name == "ray":
        return RayExecutor(address, num_cpus=num_cpus)
    raise ValueError(f"executor must be one of {list(EXECUTORS)}, got {name!r}")


def serial_map(fn: Callable[[T], R], tasks: Iterable[T]) -> list[R]:
    """The executor of a caller that passed none: every task here, in order."""
    return [fn(t) for t in tasks]


def mapper(executor: Executor | None) -> Callable[[Callable[[T], R], Sequence[T]], list[R]]:
    return serial_map if executor is None else executor.map


# -- command lines ---------------------------------------------------------------------------
def add_arguments(parser: Any, jobs: int | None = 1) -> None:
    """``--executor``, ``--ray-address`` (and ``--jobs`` unless ``jobs`` is None) on ``parser``."""
    parser.add_argument("--executor", default="local", metavar="{local,ray}",
                        help="where the tasks run: local (default) or ray")
    parser.add_argument("--ray-address", help="running Ray cluster (host:port, ray://host:port or auto); "
                        "default with --executor ray: start a local Ray")
    if jobs is not None:
        parser.add_argument("--jobs", type=int, default=jobs, help=f"local processes (default {jobs})")


def from_args(parser: Any, args: Any) -> LocalExecutor | RayExecutor:
    """The executor the parsed flags ask for; a bad flag exits through ``parser.error`` naming it."""
    if args.executor not in EXECUTORS:
        parser.error(f"--executor must be one of {', '.join(EXECUTORS)}, got {args.executor!r}")
    jobs = getattr(args, "jobs", 1)
    if jobs is None or isinstance(jobs, bool) or jobs <= 0:
        parser.error(f"--jobs must be a positive integer, got {jobs}")
    if args.ray_address is not None and args.executor != "ray":
        parser.error("--ray-address needs --executor ray")
    try:
        return make_executor(args.executor, jobs=jobs, address=args.ray_address)
    except ValueError as err:
        parser.error(f"--ray-address: {err}")
    raise AssertionError  # parser.error exits
