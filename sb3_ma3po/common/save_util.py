"""Saving that never clobbers the previous file."""

from __future__ import annotations

import io
import os
import pathlib
import tempfile
from collections.abc import Callable, Iterable


def save_atomically(write: Callable[[io.BytesIO], None], path: str | pathlib.Path | io.BufferedIOBase) -> None:
    """Run ``write`` into memory, then move the bytes into ``path`` in one ``os.replace``.

    If ``write`` fails, ``path`` keeps what it had. Like SB3, a path without a suffix gets ``.zip``.
    File objects are written directly.
    """
    if not isinstance(path, (str, os.PathLike)):
        write(path)
        return
    path = pathlib.Path(path)
    if path.suffix == "":
        path = path.with_suffix(".zip")
    path.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    write(buffer)
    handle, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(handle, "wb") as file:
            file.write(buffer.getvalue())
        os.replace(tmp_name, path)
    except BaseException:
        if os.path.exists(tmp_name):
            os.remove(tmp_name)
        raise


class AtomicSaveMixin:
    """Makes an SB3 algorithm's ``save`` atomic: a save that fails leaves the previous file as it was."""

    def save(
        self,
        path: str | pathlib.Path | io.BufferedIOBase,
        exclude: Iterable[str] | None = None,
        include: Iterable[str] | None = None,
    ) -> None:
        save_atomically(lambda target: super(AtomicSaveMixin, self).save(target, exclude, include), path)  # type: ignore[misc]
