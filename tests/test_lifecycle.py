"""A job's processes and its results folder: workers die with their job, one writer per folder.

kill -9 gives a job no chance to clean up, so the workers must notice on their own that
their parent is gone (:func:`gfm_env.executor.die_with_parent`), before they write another
file. A second job on a folder in use refuses, naming the other process, and a lock left by
a dead job is taken over (:func:`gfm_env.results.folder_lock`).
"""

import multiprocessing.connection
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gfm_env.results import FolderBusy, folder_lock

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "gfm_env.experiments.cli"]


def children(pid: int) -> list[int]:
    """Every live descendant of ``pid`` (from /proc)."""
    parent_of = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if fields[0] != "Z":
                parent_of[int(entry.name)] = int(fields[1])
    found, frontier = [], [pid]
    while frontier:
        p = frontier.pop()
        kids = [c for c, pp in parent_of.items() if pp == p]
        found += kids
        frontier += kids
    return found


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def snapshot(folder: Path) -> dict[str, int]:
    return {str(p.relative_to(folder)): p.stat().st_mtime_ns for p in folder.rglob("*") if p.is_file()}


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_kill_9_of_a_two_process_job_leaves_no_worker_and_no_later_file(tmp_path):
    out = tmp_path / "bench"
    job = subprocess.Popen([*CLI, "benchmark", "--quick", "--train-events", "4000", "--jobs", "2", "--out", str(out)],
                           cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 600
        while not list(out.glob("rl/*/checkpoints/*_steps.zip")):  # the workers are training and writing
            assert job.poll() is None and time.time() < deadline, "the job ended before its workers trained"
            time.sleep(0.2)
        workers = children(job.pid)
        assert len(workers) >= 2
        job.send_signal(signal.SIGKILL)
        job.wait()
        deadline = time.time() + 10
        while any(alive(w) for w in workers) and time.time() < deadline:
            time.sleep(0.1)
        assert not [w for w in workers if alive(w)], "workers outlived their job"
        before = snapshot(out)
        time.sleep(3)
        assert snapshot(out) == before  # nothing written after the job was gone
    finally:
        if job.poll() is None:
            job.kill()


def test_one_writer_per_folder_and_a_dead_holder_is_taken_over(tmp_path):
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from gfm_env.results import folder_lock\n"
                               f"with folder_lock({str(tmp_path)!r}):\n    print('held', flush=True); time.sleep(600)"],
                              cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(FolderBusy, match=f"pid {holder.pid}"):
            with folder_lock(tmp_path):
                pass
        res = subprocess.run([*CLI, "sweep", "--quick", "--out", str(tmp_path)], cwd=ROOT, capture_output=True,
                             text=True, timeout=300)
        assert res.returncode == 2 and "--out" in res.stderr and f"pid {holder.pid}" in res.stderr
        assert "Traceback" not in res.stderr
    finally:
        holder.kill()
        holder.wait()
    with folder_lock(tmp_path):  # the dead holder's lock is free again
        with folder_lock(tmp_path):  # and re-entrant within a process
            pass
    assert "pid" not in (tmp_path / ".gfm_env.lock").read_text()


def test_an_interrupted_local_executor_stops_its_workers():
    """An exception (Ctrl-C) in a job: queued tasks are cancelled and the workers terminated,
    instead of the job waiting for them."""
    from gfm_env.executor import LocalExecutor

    ex = LocalExecutor(2)
    ex.map(abs, [-1, -2])
    workers = list(ex._pool._processes.values())
    with pytest.raises(KeyboardInterrupt):
        with ex:
            raise KeyboardInterrupt
    # A worker has exited when its sentinel is ready. (is_alive() can still read True for an
    # instant: the pool's manager thread reaps the same workers, and a worker it reaped first
    # has its exit code set by that thread, not this one.)
    exited = multiprocessing.connection.wait([p.sentinel for p in workers], timeout=0)
    assert ex._pool is None and workers and len(exited) == len(workers)
    assert os.getpid()  # this process is fine
