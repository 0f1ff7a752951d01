"""SIGTERM handled like Ctrl-C, and saves that an interrupt does not cut in two.

rl_zoo3 saves the model when training stops on ``KeyboardInterrupt`` (Ctrl-C), but ``kill``, cluster
schedulers and container runtimes send SIGTERM, which Python does not turn into anything: the process dies
and the run is lost. Inside :func:`handle_termination` both SIGINT and SIGTERM raise :class:`Interrupted`, a
``KeyboardInterrupt``, so every ``except KeyboardInterrupt`` that saves (rl_zoo3's ``learn``, the experiment
runner) saves on either signal. A signal that arrives inside :func:`protected` (a save in progress) waits
until the block is done, so an interrupt never leaves half a set of files behind. Under
``handle_termination(once=True)`` (the zoo launcher) only the first signal interrupts: later ones, a second Ctrl-C
or a scheduler's repeated SIGTERM while the final saves run, are recorded (:func:`received`) and change nothing
(``kill -9`` still ends the process).

Signals reach Python's main thread only: elsewhere both context managers do nothing.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from typing import Any, ClassVar

HANDLED = (signal.SIGINT, signal.SIGTERM)


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived; ``signum`` says which."""

    def __init__(self, signum: int):
        super().__init__(f"interrupted by {signal.Signals(signum).name}")
        self.signum = signum


class _State:
    installed = 0  # nesting depth of handle_termination
    protected = 0  # nesting depth of protected
    pending: int | None = None  # a signal that arrived inside protected, raised when it ends
    once = False  # only the first signal interrupts (handle_termination(once=True))
    stopping = False  # under once: the first signal has interrupted
    received: ClassVar[list[int]] = []  # every signal handled, in order


_state = _State()


def _interrupt(signum: int) -> Interrupted:
    if _state.once:
        _state.stopping = True
    return Interrupted(signum)


def _handler(signum: int, frame: Any) -> None:
    _state.received.append(signum)
    if _state.stopping:
        return
    if _state.protected > 0:
        if _state.pending is None:
            _state.pending = signum
        return
    raise _interrupt(signum)


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextlib.contextmanager
def handle_termination(once: bool = False) -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM raise :class:`Interrupted` (deferred inside :func:`protected`).

    The previous handlers come back when the block ends (in a Ray worker: Ray's own SIGTERM handler).

    :param once: only the first signal interrupts; later ones are recorded and ignored, so that the saves after
        the interrupt run to their end (without it, a second signal interrupts what the first one's handling does,
        e.g. the experiment runner's wait for its tasks' checkpoints)
    """
    if not _in_main_thread():
        yield
        return
    previous = {signum: signal.signal(signum, _handler) for signum in HANDLED}
    outer = (_state.once, _state.stopping)
    _state.installed += 1
    _state.once, _state.stopping = once, False
    try:
        yield
    finally:
        _state.installed -= 1
        _state.once, _state.stopping = outer
        if _state.installed == 0:
            _state.pending = None
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def hold() -> None:
    """Start holding SIGINT / SIGTERM (nestable; the explicit form of :func:`protected` for blocks that span calls)."""
    if _in_main_thread():
        _state.protected += 1


def release() -> None:
    """End one :func:`hold`; when none is left, raise the signal that arrived meanwhile, if any."""
    if not _in_main_thread() or _state.protected == 0:
        return
    _state.protected -= 1
    if _state.protected == 0 and _state.pending is not None:
        signum, _state.pending = _state.pending, None
        raise _interrupt(signum)


def holds() -> int:
    """How many holds are open."""
    return _state.protected


def reset_holds(depth: int = 0) -> None:
    """Back to ``depth`` open holds without raising (after an exception left a block that held)."""
    if _in_main_thread():
        _state.protected = depth
        if depth == 0:
            _state.pending = None


@contextlib.contextmanager
def protected() -> Iterator[None]:
    """A block that SIGINT / SIGTERM do not interrupt: a signal that arrives inside is raised when it ends.

    (Only under :func:`handle_termination`; a block left by an exception does not add the interrupt to it.)
    """
    depth = holds()
    hold()
    try:
        yield
    except BaseException:
        reset_holds(depth)
        raise
    release()


def received() -> list[int]:
    """The signals handled so far in this process (a copy), oldest first."""
    return list(_state.received)


def exit_code(signum: int) -> int:
    """What a shell reports for a process that a signal ended: ``128 + signum`` (143 for SIGTERM)."""
    return 128 + signum
