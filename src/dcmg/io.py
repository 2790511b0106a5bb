"""Writing results: tables (CSV or Parquet), JSON summaries and figures, each written atomically
(to a temporary file in the same directory, then renamed), so an interrupted run never leaves a
half-written file behind. It knows no result: each result's ``write`` names its files."""

from __future__ import annotations

import json
import math
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .errors import WriteError

__all__ = [
    "MANIFEST", "atomic_write", "check_output_dir", "check_output_file", "output_dir",
    "process_alive", "save", "save_figure", "save_figures", "to_json", "write_bytes",
    "write_frame", "write_npz", "write_text",
]


def _clean(obj):
    """JSON-safe copy: numpy scalars to Python, NaN/inf to None."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, np.bool_ | bool):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        f = float(obj)
        return f if math.isfinite(f) else None
    return obj


def to_json(obj, indent: int | None = 2) -> str:
    return json.dumps(_clean(obj), indent=indent)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: Path, write) -> Path:
    """Call ``write(tmp_path)`` and move the result onto ``path``; a failure of the file system
    (a full disk, a file-size limit, a read-only or vanished directory) is a one-line
    :class:`WriteError` naming the file, and leaves no partial file."""
    path = Path(path)
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
        os.close(fd)
        write(Path(tmp))
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except OSError as e:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        raise WriteError(f"{path}: cannot write it ({e.strerror or e})") from None
    except BaseException:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        raise
    return path


#: written last into every output directory: its files, sizes and checksums (a complete run)
MANIFEST = "manifest.json"
_PARTIAL, _OLD = ".dcmg-partial-", ".dcmg-old-"


def check_output_dir(path) -> Path:
    """Validate an output directory before a computation: it may be new, empty, or an earlier dcmg
    output (it has a manifest), and its parent must be writable. One-line InputError otherwise."""
    from .arguments import FilePath
    from .errors import InputError

    FilePath().check(path, "--out", "output directory")
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise InputError(f"--out {str(path)!r}: exists and is not a directory")
    if p.is_dir() and any(p.iterdir()) and not (p / MANIFEST).is_file():
        raise InputError(f"--out {str(path)!r}: exists, is not empty and is not a dcmg output "
                         f"directory (no {MANIFEST}); choose a new or empty directory")
    _probe_writable(p.resolve().parent, path)
    if p.is_dir() and not os.access(p, os.W_OK):   # it is moved aside when replaced
        raise InputError(f"--out {str(path)!r}: cannot replace it (the directory is not writable)")
    return p


def _probe_writable(parent: Path, path) -> None:
    """Write a test file into ``parent``, or into its nearest existing ancestor when it does not
    exist yet (nothing is created: a command refused later leaves no directory behind); one-line
    InputError if that fails."""
    from .errors import InputError

    try:
        base = parent
        while not base.exists() and base != base.parent:
            base = base.parent
        if not base.is_dir():
            raise NotADirectoryError(20, "not a directory", str(base))
        fd, tmp = tempfile.mkstemp(prefix=".dcmg-write-test.", dir=base)
        os.close(fd)
        os.unlink(tmp)
    except OSError as e:
        raise InputError(f"--out {str(path)!r}: cannot write there ({e.strerror or e})") from None


def check_output_file(path) -> Path:
    """Validate a file to write (``--out case.toml``) before the work: not a directory, and its
    directory writable."""
    from .arguments import FilePath
    from .errors import InputError

    FilePath().check(path, "--out", "output file")
    p = Path(path)
    if p.is_dir():
        raise InputError(f"--out {str(path)!r}: is a directory (give a file name)")
    _probe_writable(p.resolve().parent, path)
    return p


def process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _clean_stale(parent: Path, name: str) -> None:
    """What runs that were killed left beside ``name`` (their process is gone): an earlier output
    moved aside by a run killed before it put its own in place goes back (the fallback of
    :func:`_swap`), everything else is removed. Names are compared, not globbed: a name may hold
    ``*`` or ``[``."""
    import shutil

    prefix = f".{name}.dcmg-"
    for q in sorted(parent.iterdir()) if parent.is_dir() else ():
        if not q.name.startswith(prefix):
            continue
        try:
            pid = int(q.name.rsplit("-", 2)[-2])
        except (ValueError, IndexError):
            continue
        if process_alive(pid):
            continue
        kept = q / name
        if q.name.startswith(f".{name}{_OLD}") and kept.is_dir() and not (parent / name).exists():
            os.replace(kept, parent / name)
        shutil.rmtree(q, ignore_errors=True)


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one step (Linux ``renameat2(RENAME_EXCHANGE)``, through libc: the Python
    standard library has no call for it). False where the system or the file system lacks it."""
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    rc = fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange)
    return rc == 0


def _swap(new: Path, out: Path) -> None:
    """Put directory ``new`` at ``out``, replacing an earlier one, so that a kill at any moment
    leaves an output at ``out``: an atomic exchange where the system has one; else the earlier
    output is moved aside first and a later run puts it back if this one is killed before the
    second rename (:func:`_clean_stale`)."""
    import shutil

    if not out.exists():
        os.replace(new, out)
        return
    if _exchange(new, out):
        shutil.rmtree(new, ignore_errors=True)          # now the earlier output
        return
    old = Path(tempfile.mkdtemp(prefix=f".{out.name}{_OLD}{os.getpid()}-", dir=out.parent))
    os.replace(out, old / out.name)
    os.replace(new, out)
    shutil.rmtree(old, ignore_errors=True)


@contextmanager
def output_dir(path, complete: bool = True):
    """Write a result as a unit: files go to a temporary sibling directory, a manifest (every file
    with its size and SHA-256) is written last, and the directory is renamed into place, replacing
    an earlier dcmg output there. A killed run leaves the earlier output untouched; a failure
    removes the partial directory; a complete result that cannot be put in place (the earlier
    output cannot be moved) is kept beside it as ``<name>.unplaced-<pid>``, named in the error;
    what killed runs left behind is removed by the next run."""
    import shutil

    out = check_output_dir(path).resolve()
    parent = out.parent
    parent.mkdir(parents=True, exist_ok=True)
    _clean_stale(parent, out.name)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}{_PARTIAL}{os.getpid()}-", dir=parent))
    try:
        yield tmp
        _write_manifest(tmp, complete)
        os.chmod(tmp, 0o777 & ~_umask())
    except OSError as e:
        shutil.rmtree(tmp, ignore_errors=True)
        raise WriteError(f"--out {str(path)!r}: cannot write the result ({e.strerror or e}"
                         f"{': ' + str(e.filename) if e.filename else ''})") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    try:
        _swap(tmp, out)
    except OSError as e:            # the result is complete: keep it where the user can see it
        kept = parent / f"{out.name}.unplaced-{os.getpid()}"
        try:
            os.replace(tmp, kept)
        except OSError:
            kept = tmp
        raise WriteError(f"--out {str(path)!r}: the result could not be put in place "
                         f"({e.strerror or e}); it is kept in {kept}") from None


def _write_manifest(d: Path, complete: bool = True) -> None:
    import hashlib
    from datetime import UTC, datetime

    from .version import __version__

    files = []
    for f in sorted(q for q in d.rglob("*") if q.is_file()):
        h = hashlib.sha256(f.read_bytes()).hexdigest()
        files.append({"path": f.relative_to(d).as_posix(), "bytes": f.stat().st_size,
                      "sha256": h})
    write_text(d / MANIFEST, to_json({"dcmg": __version__, "complete": complete,
                                      "written": datetime.now(UTC).isoformat(timespec="seconds"),
                                      "files": files}))


def write_bytes(path: Path, data: bytes) -> Path:
    return atomic_write(path, lambda p: p.write_bytes(data))


def write_text(path: Path, text: str) -> Path:
    return atomic_write(path, lambda p: p.write_text(text, encoding="utf-8"))


def write_frame(df, path: Path, fmt: str = "csv") -> Path:
    if fmt == "csv":
        return atomic_write(path, lambda p: df.to_csv(p, float_format="%.10g"))
    if fmt == "parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            from .errors import InputError

            raise InputError("--format parquet needs pyarrow: pip install 'dcmg[parquet]'") from None
        return atomic_write(path, lambda p: df.to_parquet(p))
    raise ValueError(f"unknown table format {fmt!r} (csv or parquet)")


def save_figure(fig, path: Path, dpi: int = 130) -> Path:
    out = atomic_write(path, lambda p: fig.savefig(p, dpi=dpi, format=path.suffix[1:]))
    return out


def save_figures(fig, *paths: Path) -> list[Path]:
    """Save one figure under each path (format from the suffix), then close it."""
    import matplotlib.pyplot as plt

    try:
        return [save_figure(fig, p) for p in paths]
    finally:
        plt.close(fig)


def write_npz(path: Path, data: dict) -> Path:
    """``data`` (name -> array; object arrays stored as strings) as one ``.npz`` file."""
    def write(p):
        with open(p, "wb") as f:
            np.savez(f, **{k: (v.astype(str) if v.dtype == object else v) for k, v in data.items()})

    return atomic_write(path, write)


def save(out, *writers, complete: bool = True) -> list[Path]:
    """Run ``writer(directory)`` for each writer inside one :func:`output_dir` unit at ``out``;
    the paths returned are those of the final directory. ``complete=False`` marks a partial
    result (a run that failed part way) in the manifest."""
    final = check_output_dir(out).resolve()
    with output_dir(out, complete=complete) as d:
        written = [p for w in writers for p in w(d)]
    return [final / Path(p).relative_to(d) for p in written] + [final / MANIFEST]
