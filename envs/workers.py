"""Simulator workers in local processes: each holds an object built by ``factory(*args)`` and runs its methods on
request (``env.num_workers`` of the driving domains and of ``env=pettingzoo env.worker_backend=process``).

One pipe per worker; a call sends every worker its arguments first and then collects the answers, so the workers
step concurrently. Workers are forked (they start in milliseconds, need no importable ``__main__`` and run only the
simulator, never the learner's torch threads), ignore SIGINT (the parent decides when they stop: Ctrl-C reaches the
parent, whose ``close`` ends them) and exit when the parent process is gone, so none outlives the run — on a normal
exit, an exception or a signal. A worker's exception reaches the
parent as :class:`WorkerError` with the worker's traceback; a worker that died is named with its exit code.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import traceback
from collections.abc import Callable, Sequence
from typing import Any

CLOSE = "__close__"
PARENT_CHECK_S = 0.5
"""How often an idle worker checks that its parent still lives (seconds)."""


class WorkerError(RuntimeError):
    """A simulator worker raised or died."""


def _serve(conn, factory: Callable, args: tuple, parent: int, inherited: list) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for end in inherited:  # the parent's ends of the pipes (forked copies): only the parent may hold them
        end.close()
    try:
        obj = factory(*args)
    except BaseException:  # noqa: BLE001 - reported to the parent
        conn.send(("error", traceback.format_exc()))
        return
    conn.send(("ok", None))
    while True:
        try:
            if not conn.poll(PARENT_CHECK_S):
                if os.getppid() != parent:  # orphaned (the parent was killed): nobody will ask again
                    break
                continue
            method, call_args = conn.recv()
        except (EOFError, OSError):  # the parent is gone
            break
        try:
            if method == CLOSE:
                getattr(obj, "close", lambda: None)()
                conn.send(("ok", None))
                break
            conn.send(("ok", getattr(obj, method)(*call_args)))
        except BaseException:  # noqa: BLE001
            conn.send(("error", traceback.format_exc()))
    conn.close()


class ProcessWorkers:
    """``len(args)`` worker processes, worker i holding ``factory(*args[i])``."""

    def __init__(self, factory: Callable, args: Sequence[tuple], name: str = "env"):
        ctx = mp.get_context("fork")
        self.name, self.procs, self.conns = name, [], []
        try:
            for i, a in enumerate(args):
                parent, child = ctx.Pipe()
                proc = ctx.Process(target=_serve, name=f"dectl-{name}-{i}", daemon=True,
                                   args=(child, factory, tuple(a), os.getpid(), [*self.conns, parent]))
                proc.start()
                child.close()
                self.procs.append(proc)
                self.conns.append(parent)
            self._collect()
        except BaseException:
            self.close()
            raise

    @property
    def pids(self) -> list[int]:
        return [p.pid for p in self.procs]

    def call(self, method: str, args: Sequence[tuple]) -> list[Any]:
        """``method(*args[i])`` on every worker i, concurrently; their results in order."""
        for i, (conn, a) in enumerate(zip(self.conns, args, strict=True)):
            try:
                conn.send((method, tuple(a)))
            except (BrokenPipeError, OSError):
                raise self._died(i) from None
        return self._collect()

    def call_one(self, i: int, method: str, args: Sequence) -> Any:
        """``method(*args)`` on worker i only."""
        try:
            self.conns[i].send((method, tuple(args)))
        except (BrokenPipeError, OSError):
            raise self._died(i) from None
        return self._collect([i])[0]

    def _collect(self, which: Sequence[int] | None = None) -> list[Any]:
        results, error = [], None
        for i in range(len(self.conns)) if which is None else which:
            conn = self.conns[i]  # every answer is read, so the pipes stay in step after an error
            try:
                status, value = conn.recv()
            except (EOFError, OSError):
                error = error or self._died(i)
                results.append(None)
                continue
            if status == "error":
                error = error or WorkerError(f"{self.name} worker {i} (pid {self.procs[i].pid}) failed:\n{value}")
            results.append(value)
        if error is not None:
            raise error
        return results

    def _died(self, i: int) -> WorkerError:
        proc = self.procs[i]
        proc.join(timeout=1.0)
        return WorkerError(f"{self.name} worker {i} (pid {proc.pid}) died (exit code {proc.exitcode}).")

    def close(self, timeout: float = 5.0) -> None:
        """Ask every worker to close its object and exit; terminate whichever does not within ``timeout``."""
        for conn, proc in zip(self.conns, self.procs, strict=False):
            if proc.is_alive():
                try:
                    conn.send((CLOSE, ()))
                except (BrokenPipeError, OSError):
                    pass
        for proc in self.procs:
            proc.join(timeout=timeout)
            if proc.is_alive():
                proc.terminate()
                proc.join(timeout=1.0)
            if proc.is_alive():
                proc.kill()
                proc.join()
        for conn in self.conns:
            conn.close()
        self.procs, self.conns = [], []
