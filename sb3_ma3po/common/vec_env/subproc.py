"""Env copies in worker processes, with a lean protocol: the arrays of a step travel in shared memory.

Each worker runs a :class:`~sb3_ma3po.common.vec_env.parallel_env_copies.ParallelEnvCopies` of its share of the
copies. Observations, global states, rewards, terminations, truncations and actions live in shared-memory
arrays that the workers and the main process read and write in place; the pipes carry only a short command
per step and, back, the infos of copies whose episode just ended (terminal observations and state, the team
episode statistics, ``TimeLimit.truncated``, the reset infos) — per-step infos of the envs themselves are
not sent. SuperSuit's ``ProcConcatVec``, which this replaces, deep-copies every row's info every step; on
2 cores it ran slower than stepping in process.

With ``num_cpus=k`` the main process steps the first share itself and ``k - 1`` workers step the others, all
at once: the main process would otherwise only wait, and waking it up after the workers' step (hundreds of µs
on a virtual machine) would sit on every step's critical path. On 2 cores this took Humanoid 9|8 from 1.22x
to 1.47x of in-process stepping (``scripts/bench_subproc.py``).

Workers are started with ``forkserver`` (no copy of the parent's threads); the env factory travels to them with
cloudpickle, as in SB3's ``SubprocVecEnv``: a registered id, a module-level function, a lambda, a
``functools.partial`` or a closure (PettingZoo's ``parallel_env`` itself is one), also from a notebook or a script
read from stdin.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import traceback
from collections.abc import Callable, Sequence
from multiprocessing import shared_memory
from typing import Any

import numpy as np
from pettingzoo.utils.env import ParallelEnv
from stable_baselines3.common.vec_env.base_vec_env import CloudpickleWrapper

from sb3_ma3po.common.vec_env.parallel_env_copies import ParallelEnvCopies


def _shared_arrays(shapes: dict[str, tuple[tuple[int, ...], Any]], names: dict[str, str] | None = None):
    """Shared-memory blocks and the NumPy arrays over them (created, or attached to by ``names``)."""
    blocks, arrays = {}, {}
    for field, (shape, dtype) in shapes.items():
        size = max(int(np.prod(shape)) * np.dtype(dtype).itemsize, 1)
        block = shared_memory.SharedMemory(create=names is None, size=size, name=None if names is None else names[field])
        blocks[field] = block
        arrays[field] = np.ndarray(shape, dtype=dtype, buffer=block.buf)
    return blocks, arrays


def _end_of_episode_infos(
    infos: list[dict], terminations: np.ndarray, truncations: np.ndarray, reset_infos: list[dict], row_start: int
) -> list:
    """``(row, info, reset_info)`` of the rows whose episode ended (rows of the whole VecEnv): all a worker sends
    back after a step."""
    ended = np.flatnonzero(terminations | truncations)
    return [(row_start + int(row), infos[row], reset_infos[row]) for row in ended]


class _Share:
    """One share of the copies (a worker's, or the main process' own): steps its :class:`ParallelEnvCopies` from
    and into its rows of the step arrays.

    :param copies: the share's copies
    :param arrays: the step arrays of the whole VecEnv (shared memory in a worker)
    :param row_start: the share's first row
    :param copy_start: the share's first copy
    """

    def __init__(self, copies: ParallelEnvCopies, arrays: dict[str, np.ndarray], row_start: int, copy_start: int):
        self.copies, self.arrays, self.row_start, self.copy_start = copies, arrays, row_start, copy_start
        self.rows = slice(row_start, row_start + copies.num_envs)

    def _write_states(self, infos: list[dict]) -> None:
        states, n_agents = self.arrays["states"], self.copies.n_agents
        for c in range(self.copies.n_envs):
            states[self.copy_start + c] = infos[c * n_agents].pop("state")

    def step(self) -> list:
        """Step with the share's rows of the actions; returns the rows that ended, with their infos."""
        arrays, rows = self.arrays, self.rows
        obs, rewards, terminations, truncations, infos = self.copies.step(arrays["actions"][rows])
        arrays["obs"][rows], arrays["rewards"][rows] = obs, rewards
        arrays["terminations"][rows], arrays["truncations"][rows] = terminations, truncations
        self._write_states(infos)
        return _end_of_episode_infos(infos, terminations, truncations, self.copies.reset_infos, self.row_start)

    def reset(self, seeds: list[int | None], options: dict | None) -> list[dict]:
        obs, infos = self.copies.reset(seed=seeds, options=options)
        self.arrays["obs"][self.rows] = obs
        self._write_states(infos)
        return infos

    def render_all(self) -> list[Any]:
        return [self.copies.render(c) for c in range(self.copies.n_envs)]


def _worker(
    wrapped_factory: CloudpickleWrapper,
    n_envs: int,
    global_state: str,
    row_start: int,
    copy_start: int,
    names: dict[str, str],
    shapes: dict[str, tuple[tuple[int, ...], Any]],
    pipe: Any,
) -> None:
    blocks, arrays = _shared_arrays(shapes, names)
    share = _Share(ParallelEnvCopies(wrapped_factory.var, n_envs, global_state=global_state), arrays, row_start, copy_start)
    try:
        while True:
            command, payload = pipe.recv()
            if command == "step":
                pipe.send(share.step())
            elif command == "reset":
                pipe.send(share.reset(*payload))
            elif command == "render":
                pipe.send(share.render_all())
            elif command == "close":
                share.copies.close()
                pipe.send(None)
                break
            else:
                raise ValueError(f"unknown command {command!r}")
    except KeyboardInterrupt:  # the main process handles Ctrl-C / SIGTERM and closes us
        pass
    except BaseException as error:  # hand the error to the main process instead of dying silently
        pipe.send(("error", f"{type(error).__name__}: {error}\n{traceback.format_exc()}"))
    finally:
        for block in blocks.values():
            block.close()


class SubprocessCopies:
    """``n_envs`` env copies spread over worker processes, with :class:`ParallelEnvCopies`' interface.

    :param factory: builds one PettingZoo ``ParallelEnv`` (serialised with cloudpickle)
    :param sizes: env copies per worker
    :param template: a :class:`ParallelEnvCopies` of the same env (for the spaces)
    :param global_state: passed to every worker's :class:`ParallelEnvCopies`
    :param start_method: the multiprocessing start method
    :param in_process: the first share (``sizes[0]`` copies) is stepped by this process, while the workers
        step theirs: ``num_cpus`` CPUs are used by ``num_cpus - 1`` workers and this process, which would
        otherwise only wait, and no wake-up of this process sits on the step's critical path
    """

    def __init__(
        self,
        factory: Callable[[], ParallelEnv],
        sizes: Sequence[int],
        template: ParallelEnvCopies,
        global_state: str = "auto",
        start_method: str = "forkserver",
        in_process: bool = True,
    ):
        n_agents, n_envs = template.n_agents, int(sum(sizes))
        self.n_agents, self.n_envs, self.num_envs = n_agents, n_envs, n_envs * n_agents
        rows = self.num_envs
        shapes = {
            "obs": ((rows, template.padding.obs_dim), np.float32),
            "rewards": ((rows,), np.float32),
            "terminations": ((rows,), np.bool_),
            "truncations": ((rows,), np.bool_),
            "actions": ((rows, template.padding.act_dim), np.float32),
            "states": ((n_envs, int(template.state_space.shape[0])), np.float32),
        }
        self._blocks, self._arrays = _shared_arrays(shapes)
        names = {field: block.name for field, block in self._blocks.items()}
        context = mp.get_context(start_method)
        self._pipes, self._processes, self._copy_starts = [], [], []
        self._local: _Share | None = None
        self._closed = False
        try:
            if in_process:
                self._local = _Share(ParallelEnvCopies(factory, sizes[0], global_state=global_state), self._arrays, 0, 0)
            wrapped_factory = CloudpickleWrapper(factory)
            row_start = copy_start = 0
            for index, size in enumerate(sizes):
                if index == 0 and self._local is not None:
                    row_start, copy_start = size * n_agents, size
                    continue
                parent, child = context.Pipe()
                process = context.Process(  # type: ignore[attr-defined]  # typeshed's BaseContext lacks it, every context has it
                    target=_worker,
                    args=(wrapped_factory, size, global_state, row_start, copy_start, names, shapes, child),
                    daemon=True,
                )
                process.start()
                child.close()
                self._pipes.append(parent)
                self._processes.append(process)
                self._copy_starts.append(copy_start)
                row_start += size * n_agents
                copy_start += size
        except BaseException:  # e.g. a factory cloudpickle cannot serialise: no workers or shared memory left behind
            self.close()
            raise
        self.sizes = list(sizes)
        self._worker_sizes = self.sizes[1:] if self._local is not None else self.sizes
        self.reset_infos: list[dict] = [{} for _ in range(rows)]

    def _check_open(self, call: str) -> None:
        """After :meth:`close` the shared arrays are unmapped (writing to them would crash the interpreter) and the
        workers gone: refuse the call by name."""
        if self._closed:
            raise RuntimeError(f"{call}() on a closed env: close() stopped its workers and freed its shared memory.")

    def _receive(self) -> list[Any]:
        answers = []
        for pipe, process in zip(self._pipes, self._processes):
            try:
                answers.append(pipe.recv())
            except (EOFError, OSError) as error:  # the worker died without a word (killed, os._exit, a crash)
                process.join(timeout=1)
                raise RuntimeError(
                    f"An env worker (pid {process.pid}) exited with code {process.exitcode} before answering. "
                    "Its env factory has to build the env in a fresh process: what it uses must be importable "
                    "there (the worker's traceback, if any, is above)."
                ) from error
        for answer in answers:
            if isinstance(answer, tuple) and len(answer) == 2 and answer[0] == "error":
                raise RuntimeError(f"An env worker failed:\n{answer[1]}")
        return answers

    def _locally(self, work: Callable[[_Share], Any]) -> list[Any]:
        """``[work(the in-process share)]`` (``[]`` without one), run while the workers work; if it raises, the
        workers' answers to the command just sent are still collected, so the pipes stay in step."""
        if self._local is None:
            return []
        try:
            return [work(self._local)]
        except BaseException:
            with contextlib.suppress(Exception):
                self._receive()
            raise

    def _with_states(self, infos: list[dict]) -> list[dict]:
        """The global states in the first row's info of every copy, as :class:`ParallelEnvCopies` gives them."""
        states = self._arrays["states"].copy()
        for c in range(self.n_envs):
            infos[c * self.n_agents]["state"] = states[c]
        return infos

    def reset(self, seed: Sequence[int | None] | None = None, options: dict | None = None) -> tuple[np.ndarray, list[dict]]:
        """Reset every copy; copy ``c`` gets ``seed[c]``."""
        self._check_open("reset")
        seeds: list[int | None] = list(seed) if seed is not None else [None] * self.n_envs
        for pipe, start, size in zip(self._pipes, self._copy_starts, self._worker_sizes):
            pipe.send(("reset", (seeds[start : start + size], options)))
        local = self._locally(lambda share: share.reset(seeds[: self.sizes[0]], options))
        infos = [info for answer in [*local, *self._receive()] for info in answer]
        self.reset_infos = [dict(info) for info in infos]
        return self._arrays["obs"].copy(), self._with_states(infos)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[dict]]:
        self._check_open("step")
        self._arrays["actions"][:] = actions
        for pipe in self._pipes:
            pipe.send(("step", None))
        local = self._locally(_Share.step)
        ended = [item for answer in [*local, *self._receive()] for item in answer]
        infos: list[dict] = [{} for _ in range(self.num_envs)]  # per-step infos of the envs are not sent
        for row, info, reset_info in ended:
            infos[row] = info
            self.reset_infos[row] = reset_info
        a = self._arrays
        return (
            a["obs"].copy(),
            a["rewards"].copy(),
            a["terminations"].copy(),
            a["truncations"].copy(),
            self._with_states(infos),
        )

    def render_all(self) -> list[Any]:
        """One frame per env copy."""
        self._check_open("render")
        for pipe in self._pipes:
            pipe.send(("render", None))
        local = self._locally(_Share.render_all)
        return [frame for answer in [*local, *self._receive()] for frame in answer]

    def render(self, copy: int = 0) -> Any:
        return self.render_all()[copy]

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._local is not None:
            with contextlib.suppress(Exception):
                self._local.copies.close()
        for pipe in self._pipes:
            try:
                pipe.send(("close", None))
                pipe.recv()
            except (BrokenPipeError, EOFError, OSError):
                pass
        for process in self._processes:
            process.join(timeout=5)
            if process.is_alive():
                process.terminate()
        for block in self._blocks.values():
            block.close()
            block.unlink()

    def __del__(self) -> None:
        with contextlib.suppress(Exception):
            self.close()
