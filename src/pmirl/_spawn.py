"""One call in a fresh Python process, beside this process's threads.

Threads of one process share its interpreter lock: work that is mostly Python (tracing a
sampler, walking agents, drawing figures) in two threads takes turns on one core. A call that
needs no shared state runs instead in a process of its own, on its own core.

The process is a new interpreter running :func:`_serve` (:data:`_BOOT`): it reads the
pickled function and arguments from its standard input and writes the pickled result (or the
exception raised) to its standard output, after any progress it reports
(:func:`report_progress`), in frames. Unlike :mod:`multiprocessing`'s ``spawn``, it does not
import the caller's main module again, so a script without an ``if __name__ == "__main__"``
guard is safe; ``fork`` is unsafe once JAX has started its threads. The process inherits the
environment (``PMIRL_JAX_CACHE`` and the like) and the standard error stream, and imports this
``pmirl``; what the function prints goes to standard error. It exits when the caller's process
ends.

A process started with ``one_thread=True`` computes on one thread (:mod:`pmirl._affinity`):
it is bound to one core (the last its caller may use) while it imports its modules and starts
JAX, then every thread of it is unbound again. The demo's hierarchical fit took ~26 CPU
seconds so, against ~40 on two XLA threads beside the demo's other work (2-core machine,
2026-12-17), and its numbers do not depend on how many cores the machine has.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import time
from collections.abc import Callable
from concurrent.futures import Future
from pathlib import Path
from threading import Lock, Thread


class SpawnError(ChildProcessError):
    """The process ended without a result (it crashed or could not start)."""


class ProcessFuture(Future):
    """The :class:`~concurrent.futures.Future` of a call in a process of its own."""

    def __init__(self) -> None:
        super().__init__()
        self._process: subprocess.Popen | None = None

    def stop(self) -> None:
        """End the process now, if it is still running (its result is then a
        :class:`SpawnError`): for a caller that no longer needs it (its other work failed)."""
        if self._process is not None and self._process.poll() is None:
            self._process.kill()


def spawned(fn: Callable, *args, progress: Callable[[int], None] | None = None) -> ProcessFuture:
    """``fn(*args)`` started in a new process; its :class:`ProcessFuture` (``stop()`` ends
    the process).

    ``fn`` must be importable (a module-level function) and its arguments picklable. The
    future's ``result()`` returns what ``fn`` returned or raises what it raised, or
    :class:`SpawnError` when the process ended without a result. ``progress(n)`` is called
    (from a thread of this process) each time the call reports ``n`` steps done with
    :func:`report_progress`; an exception of ``progress`` is what ``result()`` raises (after
    the process has ended).
    """
    with Prestarted() as process:  # ended here if the call cannot be sent (unpicklable)
        return process.call(fn, *args, progress=progress)


class Prestarted:
    """A process started now, for one call later (:meth:`call`): its interpreter starts and
    imports ``preload`` (module names) while this process does other work, so the call does
    not wait for them (importing pmirl, JAX and NumPyro takes ~3 s). :meth:`stop` (or leaving
    its ``with`` block) ends it if it was not given a call. ``one_thread``: the process
    computes on one thread (module docstring, :mod:`pmirl._affinity`)."""

    def __init__(self, preload: tuple[str, ...] = (), one_thread: bool = False) -> None:
        self._error: OSError | None = None
        self._process: subprocess.Popen | None = None
        self._used = False
        try:
            self._process = subprocess.Popen(
                [sys.executable, "-c", _BOOT, str(Path(__file__).resolve().parent.parent)]
                + [",".join(preload), "1" if one_thread else ""],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
            )
        except OSError as error:
            self._error = error

    def stop(self) -> None:
        """End the process if it is still running and was not given a call (a call's process
        is its future's: :meth:`ProcessFuture.stop`)."""
        if self._process is not None and self._process.poll() is None:
            self._process.kill()

    def __enter__(self) -> Prestarted:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()  # never given a call (the caller failed first): not left waiting

    def call(
        self, fn: Callable, *args, progress: Callable[[int], None] | None = None
    ) -> ProcessFuture:
        """``fn(*args)`` in the process (once): as :func:`spawned`."""
        if self._used:
            raise RuntimeError("a Prestarted process takes one call")
        self._used = True
        future = ProcessFuture()
        if self._process is None:
            future.set_exception(SpawnError(f"could not start {sys.executable}: {self._error}"))
            return future
        payload = pickle.dumps((fn, args), protocol=pickle.HIGHEST_PROTOCOL)
        process, self._process = self._process, None
        future._process = process
        Thread(target=_wait, args=(process, payload, fn, progress, future), daemon=True).start()
        return future


def _wait(process, payload: bytes, fn: Callable, progress, future: ProcessFuture) -> None:
    """Send the call, relay its progress, and resolve ``future`` (a thread of the caller)."""
    try:
        process.stdin.write(payload)
        process.stdin.close()
    except OSError:  # it died before reading the call: no result, said below
        pass
    reply, broken = None, None
    for tag, body in _frames(process.stdout):
        if tag == _PROGRESS and progress is not None and broken is None:
            try:
                progress(int(body))
            except Exception as error:  # noqa: BLE001 - raised by result(), not lost here
                broken = error
        elif tag == _RESULT:
            reply = body
    process.wait()
    if broken is not None:  # else the future would never be resolved
        future.set_exception(broken)
        return
    try:
        ok, value = pickle.loads(reply)
    except Exception:  # noqa: BLE001 - no result at all: say how the process ended
        future.set_exception(
            SpawnError(f"the process of {fn.__qualname__} exited with {process.returncode}")
        )
        return
    if ok:
        future.set_result(value)
    else:
        future.set_exception(value)


_PROGRESS, _RESULT = b"P", b"R"
"""The child's frames on its standard output: a tag, the body's length (8 bytes), the body."""
_reply: dict = {"out": None, "lock": Lock()}


def _frames(stream):
    """The ``(tag, body)`` frames of ``stream`` until it ends (or a frame is cut short)."""
    while True:
        head = stream.read(9)
        if len(head) < 9:
            return
        body = stream.read(int.from_bytes(head[1:], "little"))
        yield head[:1], body


def _send(tag: bytes, body: bytes) -> None:
    with _reply["lock"]:
        _reply["out"].write(tag + len(body).to_bytes(8, "little") + body)
        _reply["out"].flush()


def report_progress(n: int = 1) -> None:
    """In a started process, tell the caller that ``n`` more steps are done (its ``progress``
    callback); anywhere else, nothing."""
    if _reply["out"] is not None:
        _send(_PROGRESS, str(int(n)).encode())


_BOOT = (
    "import os, sys, importlib, importlib.util\n"
    "cores = None\n"
    "if sys.argv[3]:\n"
    "    where = os.path.join(sys.argv[1], 'pmirl', '_affinity.py')\n"
    "    spec = importlib.util.spec_from_file_location('_pmirl_affinity', where)\n"
    "    affinity = importlib.util.module_from_spec(spec)\n"
    "    spec.loader.exec_module(affinity)\n"
    "    cores = affinity.bind_to_one_core()\n"
    "if sys.argv[1] not in sys.path:\n"
    "    sys.path.insert(0, sys.argv[1])\n"
    "from pmirl._spawn import _serve\n"
    "for name in filter(None, sys.argv[2].split(',')):\n"
    "    importlib.import_module(name)\n"
    "if cores:\n"
    "    affinity.unbind(cores)\n"
    "_serve()\n"
)
"""The child's program. Where ``argv[3]`` is not empty (``one_thread``), it is first bound to
one core by :func:`pmirl._affinity.bind_to_one_core`, loaded from its file (importing it as
``pmirl._affinity`` would import pmirl, and with it NumPy and JAX, whose thread pools count the
cores they may use), and unbound after its imports (:func:`pmirl._affinity.unbind`; a system
that cannot bind it leaves it as it is). Then this ``pmirl``'s folder (``argv[1]``) on its
path where it is not already (a source tree the caller put on ``sys.path``, say; an installed
pmirl is found as usual, so site-packages never moves before the standard library), the
modules to preload (``argv[2]``, comma-separated), and :func:`_serve`."""


def _orphaned(parent: int, interval_s: float = 1.0) -> None:
    """Exit when the process that started this one has gone (interrupted, or failed before it
    waited for the result): a started fit must not run on alone."""
    while os.getppid() == parent:
        time.sleep(interval_s)
    os._exit(1)


def _serve() -> None:
    """The child's side: read ``(fn, args)``, run it, send ``(ok, result or exception)``."""
    Thread(target=_orphaned, args=(os.getppid(),), daemon=True).start()
    fn, args = pickle.loads(sys.stdin.buffer.read())
    _reply["out"] = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())  # prints go to standard error
    try:
        reply = (True, fn(*args))
    except BaseException as error:  # noqa: BLE001 - sent back to the caller
        reply = (False, error)
    try:
        data = pickle.dumps(reply, protocol=pickle.HIGHEST_PROTOCOL)
    except Exception as error:  # noqa: BLE001 - an unpicklable result or exception
        data = pickle.dumps((False, SpawnError(f"result not picklable: {error!r}")))
    _send(_RESULT, data)
    _reply["out"].close()
