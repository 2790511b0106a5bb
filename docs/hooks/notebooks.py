"""mkdocs hook: execute every tutorial notebook before the site is built.

The notebooks in ``docs/tutorials/`` are kept without outputs. On every build each one runs in a
kernel of the building Python (two at a time: one per core here), in a scratch directory with the
repository's ``examples/`` beside it, and mkdocs-jupyter renders the executed copy. A cell that
raises, or a notebook that takes longer than :data:`BUDGET_S`, fails the build. The times are
logged and written to ``tutorials/timings.json`` in the site. ``DCMG_DOCS_NOTEBOOKS=skip``
renders them unexecuted (for a quick look at the other pages while writing; CI never sets it).
"""

from __future__ import annotations

import json
import logging
import os
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from mkdocs.exceptions import PluginError

#: wall-clock seconds a tutorial may take (its promise: under a minute on 2 cores)
BUDGET_S = 60.0
#: notebooks executed at once
PARALLEL = int(os.environ.get("DCMG_DOCS_PARALLEL", "2"))

log = logging.getLogger("mkdocs.hooks.notebooks")
_TIMES: dict[str, float] = {}
_SCRATCH: list[tempfile.TemporaryDirectory] = []


def _kernels(out: Path) -> Path:
    """A kernel spec that runs this very Python (not whichever "python3" kernel a user has
    installed), in ``out/kernels/dcmg-docs``."""
    from ipykernel.kernelspec import write_kernel_spec

    kernels = out / "kernels"
    write_kernel_spec(kernels / "dcmg-docs", overrides={
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "dcmg docs"})
    return kernels


def _execute(src: Path, root: Path, out: Path) -> float:
    import nbformat
    from jupyter_client.kernelspec import KernelSpecManager
    from jupyter_client.manager import KernelManager
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError, CellTimeoutError

    work = out / src.stem
    work.mkdir(parents=True)
    os.symlink(root / "examples", work / "examples")
    nb = nbformat.read(src, as_version=4)
    # the kernel talks over local sockets (ipc), not TCP: no port, and no warning in the outputs
    km = KernelManager(kernel_name="dcmg-docs", transport="ipc",
                       kernel_spec_manager=KernelSpecManager(kernel_dirs=[str(out / "kernels")]),
                       connection_file=str(work / "kernel.json"))
    client = NotebookClient(nb, km=km, timeout=int(BUDGET_S),
                            resources={"metadata": {"path": str(work)}})
    t0 = time.perf_counter()
    try:
        client.execute(cleanup_kc=True)
    except CellTimeoutError as e:
        raise PluginError(f"{src.name}: a cell ran longer than {BUDGET_S:g} s: {e}") from None
    except CellExecutionError as e:
        raise PluginError(f"{src.name}: a cell raised an error:\n{e}") from None
    finally:
        if km.has_kernel:
            km.shutdown_kernel(now=True)
    seconds = time.perf_counter() - t0
    if seconds > BUDGET_S:
        raise PluginError(f"{src.name}: took {seconds:.1f} s, over its budget of {BUDGET_S:g} s")
    nbformat.write(nb, out / src.name)
    return seconds


def on_files(files, config):
    nbs = [f for f in files if f.src_uri.startswith("tutorials/") and f.src_uri.endswith(".ipynb")]
    if not nbs or os.environ.get("DCMG_DOCS_NOTEBOOKS") == "skip":
        return files
    scratch = tempfile.TemporaryDirectory(prefix="dcmg-tutorials-")
    _SCRATCH.append(scratch)
    out = Path(scratch.name)
    root = Path(config["config_file_path"]).resolve().parent
    srcs = [Path(f.abs_src_path) for f in nbs]
    _kernels(out)
    t0 = time.perf_counter()
    with ThreadPoolExecutor(max(1, PARALLEL)) as ex:
        times = list(ex.map(lambda s: _execute(s, root, out), srcs))
    for f, src, seconds in zip(nbs, srcs, times, strict=True):
        f.abs_src_path = str(out / src.name)      # mkdocs-jupyter renders the executed copy
        _TIMES[f.src_uri] = round(seconds, 2)
        log.info("executed %s in %.1f s", f.src_uri, seconds)
    _TIMES["all (wall)"] = round(time.perf_counter() - t0, 2)
    log.info("executed %d tutorials in %.1f s (%d at a time)", len(nbs), _TIMES["all (wall)"],
             PARALLEL)
    return files


def on_post_build(config):
    if _TIMES:
        path = Path(config["site_dir"]) / "tutorials" / "timings.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({"budget_s": BUDGET_S, "seconds": _TIMES}, indent=1))
    for s in _SCRATCH:
        s.cleanup()
    _SCRATCH.clear()
