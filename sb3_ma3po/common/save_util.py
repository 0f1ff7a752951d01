"""Saving that never clobbers the previous file, and loading that checks the algorithm class."""

from __future__ import annotations

import contextlib
import io
import json
import os
import pathlib
import stat
import tempfile
import zipfile
from collections.abc import Callable, Iterable, Iterator
from typing import Any, BinaryIO

from stable_baselines3.common.save_util import open_path

# The key under which a model's zip records the class that saved it (in the zip's ``data`` JSON).
ALGORITHM_KEY = "algorithm_class"


def _new_file_mode(path: pathlib.Path) -> int:
    """The mode a plain ``open(path, "w")`` would leave: the existing file's, else ``0o666`` minus the umask."""
    try:
        return stat.S_IMODE(os.stat(path).st_mode)
    except FileNotFoundError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike) -> Iterator[BinaryIO]:
    """A binary file to write that becomes ``path`` with one ``os.replace`` when the block ends without an error: a
    reader sees the old file or the new one, never a part, and a block left by an exception (an interrupt, a
    failed pickle) leaves the old file as it was and no temporary file behind.

    Like a plain write it follows symlinks (the link's target is replaced, the link stays) and keeps the mode of
    an existing file (a new one gets ``0o666`` minus the umask, as ``open`` gives).
    """
    target = pathlib.Path(os.path.realpath(path))
    target.parent.mkdir(parents=True, exist_ok=True)
    mode = _new_file_mode(target)
    handle, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(handle, "wb") as file:
            yield file
            file.flush()
            os.fsync(file.fileno())
        os.chmod(tmp_name, mode)
        os.replace(tmp_name, target)
    except BaseException:
        if os.path.exists(tmp_name):
            os.remove(tmp_name)
        raise


def write_atomically(path: str | os.PathLike, content: bytes) -> None:
    """Put ``content`` into ``path`` atomically (:func:`atomic_file`)."""
    with atomic_file(path) as file:
        file.write(content)


def save_atomically(
    write: Callable[[BinaryIO], None], path: str | pathlib.Path | io.BufferedIOBase, suffix: str = "zip"
) -> None:
    """Run ``write`` on a temporary file that then replaces ``path`` (:func:`atomic_file`).

    If ``write`` fails, ``path`` keeps what it had. Like SB3, a path without a suffix gets ``suffix`` (``.zip`` for
    models, ``.pkl`` for replay buffers). File objects are written directly.
    """
    if not isinstance(path, (str, os.PathLike)):
        write(path)  # type: ignore[arg-type]
        return
    path = pathlib.Path(path)
    if path.suffix == "":
        path = path.with_suffix(f".{suffix}")
    with atomic_file(path) as file:
        write(file)


def _zip_data(file: io.IOBase) -> dict[str, Any] | None:
    """The ``data`` JSON of an SB3 model zip, or ``None`` if it is not one (SB3's own load then gives the error)."""
    try:
        with zipfile.ZipFile(file) as archive:
            if "data" not in archive.namelist():
                return None
            return json.loads(archive.read("data").decode())
    except (zipfile.BadZipFile, ValueError):
        return None


def _saved_data(path: str | pathlib.Path | io.BufferedIOBase) -> dict[str, Any] | None:
    """The ``data`` JSON of the model zip at ``path`` (``None`` if it is not one)."""
    if isinstance(path, io.IOBase):  # a file object: read it where it stands, leave it open and rewound
        if not path.seekable():
            return None
        start = path.tell()
        try:
            return _zip_data(path)
        finally:
            path.seek(start)
    with open_path(path, "r", verbose=0, suffix="zip") as file:
        return _zip_data(file)


class SaveLoadMixin:
    """For every algorithm of the package: ``save`` is atomic (a save that fails leaves the previous file as it
    was) and records the class, and ``load`` refuses a zip saved by another algorithm, naming it (MAPPO's
    ``load`` would otherwise quietly rebuild an MA3PO model, say)."""

    def save(
        self,
        path: str | pathlib.Path | io.BufferedIOBase,
        exclude: Iterable[str] | None = None,
        include: Iterable[str] | None = None,
    ) -> None:
        self.__dict__[ALGORITHM_KEY] = type(self).__name__  # saved with the rest of __dict__
        save_atomically(lambda target: super(SaveLoadMixin, self).save(target, exclude, include), path)  # type: ignore[misc]

    @classmethod
    def load(cls, path: str | pathlib.Path | io.BufferedIOBase, *args: Any, **kwargs: Any) -> Any:
        data = _saved_data(path) or {}
        saved = data.get(ALGORITHM_KEY)
        if isinstance(saved, str) and saved != cls.__name__:
            raise ValueError(f"{path} holds a {saved} model, not a {cls.__name__} one: load it with {saved}.load(...).")
        policy_module = (data.get("policy_class") or {}).get("__module__", "")
        own_policies = all(p.__module__.startswith("sb3_ma3po.") for p in cls.policy_aliases.values())  # type: ignore[attr-defined]
        if saved is None and own_policies and policy_module and not policy_module.startswith("sb3_ma3po."):
            # e.g. stable-baselines3's own PPO: SB3's load then failed on a missing attribute (a TypeError on None)
            raise ValueError(
                f"{path} was not saved by sb3_ma3po (its policy comes from {policy_module}): load it with the class "
                f"that saved it, e.g. stable_baselines3.PPO.load(...)."
            )
        if (
            "share_parameters" in kwargs
            and "share_parameters" in data
            and kwargs["share_parameters"] != data["share_parameters"]
        ):
            # as SB3 refuses other policy_kwargs: the saved networks' layout cannot change (a torch state_dict error)
            raise ValueError(
                f"share_parameters: {path} was saved with share_parameters={data['share_parameters']}, which sets the "
                f"networks' layout; load cannot change it (got {kwargs['share_parameters']!r})."
            )
        return super().load(path, *args, **kwargs)  # type: ignore[misc]
