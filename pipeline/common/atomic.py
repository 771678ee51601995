"""File helpers: outputs through a temporary file and an atomic rename; file digests.

A stage that fails half-way leaves the previous outputs byte-identical.
"""

import contextlib
import hashlib
import json
import os
import tempfile
from pathlib import Path

from pipeline.common.signals import held_stops


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


_MODE = 0o666 & ~_umask()


def _tempfile(target):
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    os.chmod(tmp, _MODE)
    return Path(tmp)


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    Examples
    --------
    >>> with atomic_path("out.parquet") as tmp:          # doctest: +SKIP
    ...     frame.to_parquet(tmp)
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _tempfile(path)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_dir(path):
    """Yield a temporary folder beside ``path``; it replaces ``path`` (and whatever was there) on success.

    On failure the temporary folder is removed and ``path`` is left as it was.
    """
    import shutil

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    try:
        yield tmp
        with held_stops():
            old = None
            if path.exists():
                old = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".old", dir=path.parent))
                os.replace(path, old / path.name)
            os.replace(tmp, path)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def write_json(path, obj):
    """Write ``obj`` as indented, key-sorted JSON, atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n")


def write_text(path, text):
    """Write a text file atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)


class Staged:
    """Collect several outputs and publish them together, only if all were written.

    Each output is first written to a temporary path; :meth:`commit` renames all
    of them onto their targets.  If anything raises before, nothing is replaced.
    """

    def __init__(self):
        self._pending = []

    def path(self, target):
        target = Path(target)
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = _tempfile(target)
        self._pending.append((tmp, target))
        return tmp

    def json(self, target, obj):
        self.path(target).write_text(json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n")

    def commit(self):
        with held_stops():   # all renamed or (Ctrl-C or a kill before) none: not some of this run's and some old
            for tmp, target in self._pending:
                os.replace(tmp, target)
            self._pending = []

    def discard(self):
        with held_stops():   # no temporary file left beside the targets (or in a DVC-tracked directory)
            for tmp, _ in self._pending:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(tmp)
            self._pending = []

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.commit()
        else:
            self.discard()
        return False


def file_digest(path, algorithm="sha256"):
    """Hex digest of a file, read in 1 MiB blocks (``md5`` equals DVC's file hash)."""
    h = hashlib.new(algorithm)
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
