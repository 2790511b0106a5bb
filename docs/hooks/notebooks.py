"""mkdocs hook: execute every tutorial notebook before the site is built.

The notebooks in ``docs/tutorials/`` are kept without outputs. On every build each one runs in a
kernel of the building Python (two at a time: one per core here), in a scratch directory with the
repository's ``examples/`` beside it, and mkdocs-jupyter renders the executed copy. A cell that
raises, or a notebook that takes longer than :data:`BUDGET_S` (then stopped, with its kernel:
each runs in a process of its own), fails the build. Before them one short run loads dcmg's
compiled kernels, compiling them on a fresh install (about 40 s, once: numba caches them on
disk), so that no tutorial pays for it and two do not compile the same kernels at once. The
times, that one included, are logged and written to ``tutorials/timings.json`` in the site.
``DCMG_DOCS_NOTEBOOKS=skip`` renders them unexecuted (for a quick look at the other pages while
writing; CI never sets it).
"""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from mkdocs.exceptions import PluginError

#: wall-clock seconds a tutorial may take (its promise: under a minute on 2 cores);
#: ``DCMG_DOCS_BUDGET_S`` sets another (the hook's own test does)
BUDGET_S = float(os.environ.get("DCMG_DOCS_BUDGET_S", "60"))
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


def _run(src: Path, work: Path, kernels: Path, dest: Path) -> None:
    """Execute the notebook ``src`` in ``work`` with the kernel spec in ``kernels`` and write the
    executed copy to ``dest`` (in its own process: :func:`_execute` runs this file)."""
    import nbformat
    from jupyter_client.kernelspec import KernelSpecManager
    from jupyter_client.manager import KernelManager
    from nbclient import NotebookClient

    nb = nbformat.read(src, as_version=4)
    # the kernel talks over local sockets (ipc), not TCP: no port, and no warning in the outputs
    km = KernelManager(kernel_name="dcmg-docs", transport="ipc",
                       kernel_spec_manager=KernelSpecManager(kernel_dirs=[str(kernels)]),
                       connection_file=str(work / "kernel.json"))
    NotebookClient(nb, km=km, resources={"metadata": {"path": str(work)}}).execute()
    nbformat.write(nb, dest)


def _execute(src: Path, root: Path, out: Path) -> float:
    """Run :func:`_run` on ``src`` in a process of its own (a session: its kernel in it), killed
    with its kernel when it overruns :data:`BUDGET_S`; the seconds it took."""
    import signal

    work = out / src.stem
    work.mkdir(parents=True)
    os.symlink(root / "examples", work / "examples")
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, __file__, str(src), str(work), str(out / "kernels"),
                             str(out / src.name)], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        log_text, _ = proc.communicate(timeout=BUDGET_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        raise PluginError(f"{src.name}: over its budget of {BUDGET_S:g} s (stopped, with its "
                          "kernel)") from None
    seconds = time.perf_counter() - t0
    if proc.returncode:
        raise PluginError(f"{src.name}: a cell raised an error:\n{log_text[-4000:]}")
    return seconds


#: what loads (on a fresh install: compiles) the kernels every tutorial uses
_COMPILE = "import dcmg; dcmg.simulate(dcmg.load_case('paper4'), t_end=12.0)"


def _compile() -> float:
    t0 = time.perf_counter()
    run = subprocess.run([sys.executable, "-c", _COMPILE], capture_output=True, text=True)
    if run.returncode:
        raise PluginError(f"dcmg's kernels did not load: {run.stderr.strip()[-2000:]}")
    return time.perf_counter() - t0


def _cleanup() -> None:
    for s in _SCRATCH:
        s.cleanup()
    _SCRATCH.clear()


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
    _TIMES.clear()
    _TIMES["kernels loaded (compiled on a fresh install)"] = round(_compile(), 2)
    log.info("loaded dcmg's kernels in %.1f s", _TIMES["kernels loaded (compiled on a fresh install)"])
    t0 = time.perf_counter()
    try:
        with ThreadPoolExecutor(max(1, PARALLEL)) as ex:
            times = list(ex.map(lambda s: _execute(s, root, out), srcs))
    except BaseException:
        _cleanup()
        raise
    for f, src, seconds in zip(nbs, srcs, times, strict=True):
        f.abs_src_path = str(out / src.name)      # mkdocs-jupyter renders the executed copy
        _TIMES[f.src_uri] = round(seconds, 2)
        log.info("executed %s in %.1f s", f.src_uri, seconds)
    _TIMES["all tutorials (wall)"] = round(time.perf_counter() - t0, 2)
    log.info("executed %d tutorials in %.1f s (%d at a time)", len(nbs),
             _TIMES["all tutorials (wall)"], PARALLEL)
    return files


def on_post_build(config):
    if _TIMES:
        path = Path(config["site_dir"]) / "tutorials" / "timings.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({"budget_s": BUDGET_S, "seconds": _TIMES}, indent=1))
    _cleanup()


def on_build_error(error):
    _cleanup()


if __name__ == "__main__":
    _run(*map(Path, sys.argv[1:5]))
