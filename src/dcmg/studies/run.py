"""Running a study: serially in this process, or on Dask (a local cluster, or a scheduler's address).

Points go to the workers in chunks (tasks); each finished chunk's rows are written to the store the
moment the client receives them. A point that raises is recorded with its error and the study goes
on. A worker that dies takes its chunk with it and Dask runs the chunk again on another worker
(``distributed.scheduler.allowed-failures`` times); a chunk that still fails is recorded as failed
points. A killed client loses the chunks in flight; ``resume`` computes every point without a row.
"""

from __future__ import annotations

import math
import os
import time
import uuid
from collections.abc import Callable
from pathlib import Path

from ..arguments import AnyOf, Callback, FilePath, Flag, Instance, Integer, Real, Text, checked
from ..errors import InputError, SolverError, interrupted
from ..threads import dense_threads
from .analyses import coerce, metric_types
from .spec import Study, load_study, split_point
from .store import BOOK, Store, encode, value_kind

#: per process: the raw cases already seen (a worker builds every point from the same raw case)
_CASES: dict = {}


def _one_line(e: BaseException) -> str:
    msg = " ".join(str(e).split())
    return f"{type(e).__name__}: {msg}" if msg else type(e).__name__


@dense_threads
def evaluate(task: dict, raw_case: dict, items: list[tuple[int, dict]]) -> list[dict]:
    """Evaluate points ``items`` = [(point id, parameter values), ...] of a study ``task`` (the
    plain-data form of a :class:`Study`, :func:`task_of`): one results row per point. Runs on a
    worker; never raises for a point's failure (the row records it)."""
    import socket
    import warnings

    import numpy as np

    from ..casefile import build_case
    from ..plugins import load_plugin_source
    from .analyses import run_analysis

    for origin, text in task.get("plugins", ()):    # a worker process of its own: register them
        load_plugin_source(text, origin)
    worker = f"{socket.gethostname()}:{os.getpid()}"
    rows = []
    for pid, values in items:
        t0 = time.perf_counter()
        scheme, over, opts = split_point(values, task["scheme"], task["set"], task["options"])
        row = {"point": int(pid)}
        row.update({p: encode(values[p], task["param_kinds"][p]) for p in task["params"]})
        try:
            with warnings.catch_warnings(), np.errstate(all="ignore"):
                warnings.simplefilter("ignore")
                case = build_case(raw_case, task["case_source"], scheme, over,
                                  check_variants=False)
                m = run_analysis(task["kind"], case, opts)
            row.update({k: coerce(m[k], task["metric_kinds"][k]) for k in task["metrics"]})
            row["status"], row["error"] = "ok", ""
        except Exception as e:      # a point's failure is a result, not the study's end
            if interrupted(e):      # Ctrl-C or SIGTERM inside compiled code: the study's end
                raise KeyboardInterrupt from None
            row.update({k: coerce(None, task["metric_kinds"][k]) for k in task["metrics"]})
            row["status"], row["error"] = "failed", _one_line(e)
        row["wall_s"] = time.perf_counter() - t0
        row["worker"] = worker
        rows.append(row)
    return rows


def task_of(study: Study, param_kinds: dict) -> dict:
    """The plain data a worker needs (no pydantic objects: any dcmg of the same version reads it)."""
    types = metric_types(study.kind, study.options)
    return {"kind": study.kind, "options": study.options, "set": dict(study.spec.set),
            "scheme": study.spec.study.scheme, "case_source": study.case_source,
            "params": study.params, "param_kinds": param_kinds, "metrics": study.metrics,
            "metric_kinds": {k: types[k] for k in study.metrics},
            "plugins": [list(p) for p in study.plugins]}


def _info(study: Study, param_kinds: dict) -> dict:
    from .. import __version__

    types = metric_types(study.kind, study.options)
    cols = {"point": "int", **{p: param_kinds[p] for p in study.params}, "status": "str",
            **{m: types[m] for m in study.metrics},
            **{k: v for k, v in BOOK.items() if k not in ("point", "status")}}
    return {"name": study.name, "description": study.spec.study.description,
            "digest": study.digest, "points": study.n_points(), "analysis": study.kind,
            "params": study.params, "metrics": study.metrics, "columns": cols,
            "case": study.case_source, "scheme": study.spec.study.scheme, "dcmg": __version__}


def _chunk_size(study: Study, n_todo: int, workers: int, chunk: int | None) -> int:
    c = chunk if chunk is not None else study.spec.study.chunk
    if c != "auto":
        return int(c)
    return max(1, min(50, math.ceil(n_todo / (20 * max(workers, 1)))))


@checked(spec=AnyOf(FilePath(), Instance(Study, "a Study")), out=FilePath(none=True),
         scheduler=Text(none=True, max_len=1000), workers=Integer(1, 4096, none=True),
         serial=Flag(), resume=Flag(), chunk=Integer(1, 10_000, none=True), progress=Callback(),
         connect_timeout=Real(0.0, 3600.0, lo_open=True, unit="s"))
def study(spec: str | Path | Study, out: str | Path | None = None, scheduler: str | None = None,
          workers: int | None = None, serial: bool = False, resume: bool = False,
          chunk: int | None = None, progress: Callable[[int, int, int], None] | None = None,
          connect_timeout: float = 15.0):
    """Run a study (a study file, or a :class:`~dcmg.studies.spec.Study`).

    Parameters
    ----------
    spec : str, Path or Study
        The study file (TOML, docs/studies.md).
    out : str or Path, optional
        Results directory (default ``out/study-<name>``).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``); default: a ``LocalCluster``
        started for the study and closed after it.
    workers : int, optional
        Workers of the local cluster (default: the machine's cores). Ignored with ``scheduler``.
    serial : bool
        Run every point in this process, without Dask.
    resume : bool
        Continue the study in ``out``: compute only the points without a row.
    chunk : int, optional
        Points per task (default the study's ``chunk``, "auto": about 20 tasks per worker).
    progress : callable, optional
        Called as ``progress(done, failed, total)`` after each write.
    connect_timeout : float
        How long to try reaching ``scheduler``, to wait for its first worker, and to wait on it
        when it has no worker left mid-study [s].

    Returns
    -------
    StudyResult

    Examples
    --------
    >>> import dcmg
    >>> from pathlib import Path
    >>> _ = Path("tau.toml").write_text('''
    ... [study]
    ... name = "tau"
    ... case = "paper4"
    ... scheme = "4"
    ... [[parameter]]
    ... path = "controller.tau_p"
    ... values = [5.0, -1.0, 20.0]    # -1 breaks the parameter's bounds
    ... [analysis]
    ... kind = "eig"
    ... metrics = ["max_real", "stable"]
    ... ''')
    >>> res = dcmg.study("tau.toml", out="out/tau", serial=True)    # serial: in this process
    >>> res.counts                                    # the failing point is recorded, not fatal
    {'points': 3, 'done': 3, 'failed': 1, 'remaining': 0}
    >>> res.to_frame()["status"].tolist()
    ['ok', 'failed', 'ok']
    >>> dcmg.study("tau.toml", out="out/tau", serial=True, resume=True).complete   # nothing left
    True
    """
    from .result import open_study

    st = spec if isinstance(spec, Study) else load_study(spec)
    if serial and scheduler:
        raise InputError("serial and scheduler exclude each other")
    import pandas as pd

    pts = st.points()
    kinds = {p: value_kind([v[p] for v in pts]) for p in st.params}
    info = _info(st, kinds)
    out = Path(out) if out is not None else Path("out") / f"study-{st.name}"
    table = pd.DataFrame({"point": range(len(pts)),
                          **{p: [encode(v[p], kinds[p]) for v in pts] for p in st.params}})
    # reach the scheduler before touching the directory: a wrong address leaves nothing behind
    conn = _connect(scheduler, workers, connect_timeout) if scheduler else None
    try:
        store = Store.prepare(out, info, st.text, table, resume)
        store.lock()
    except BaseException:
        _close(conn)
        raise
    try:
        store.set_aside()                   # damaged parts: their points are computed again
        done = store.done()
        todo = [i for i in range(len(pts)) if i not in done]
        task = task_of(st, kinds)
        counts = {"done": len(done), "failed": _failed(store) if done else 0}
        total = len(pts)

        def record(rows):
            store.write(rows)
            counts["done"] += len(rows)
            counts["failed"] += sum(r["status"] != "ok" for r in rows)
            if progress is not None:
                progress(counts["done"], counts["failed"], total)

        if progress is not None:
            progress(counts["done"], counts["failed"], total)
        if todo:
            if serial:
                size = _chunk_size(st, len(todo), 1, chunk)
                for k in range(0, len(todo), size):
                    ids = todo[k:k + size]
                    record(evaluate(task, st.raw_case, [(i, pts[i]) for i in ids]))
            else:
                from .cluster_log import captured

                with captured(out):
                    _run_dask(st, task, pts, todo, conn, workers, chunk, record,
                              connect_timeout if scheduler else NO_WORKERS_S)
                conn = None
        result = open_study(out)
        if result.complete:
            store.finish(result.to_frame())
        return result
    finally:
        _close(conn)
        store.unlock()


def _close(conn) -> None:
    """Close a client and the local cluster it owns; a scheduler that is gone is not waited on."""
    if conn is None:
        return
    for part in conn:
        if part is not None:
            try:
                part.close(timeout=10)
            except Exception:       # noqa: BLE001 - already closed, or the scheduler is gone
                pass


def _failed(store: Store) -> int:
    import pyarrow.parquet as pq

    n = 0
    for f in store.parts.glob("part-*.parquet"):
        n += sum(s != "ok" for s in pq.read_table(f, columns=["status"]).column("status").to_pylist())
    return n


def _connect(scheduler: str | None, workers: int | None, timeout: float = 15.0):
    """A client (and the local cluster it owns, or None)."""
    import logging

    from distributed import Client, LocalCluster

    if scheduler:
        return _remote(scheduler, timeout), None
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=logging.ERROR)
    return Client(cluster), cluster


def _remote(scheduler: str, timeout: float):
    """A client of the scheduler at ``scheduler`` with at least one worker, within ``timeout``
    seconds. The client is made in a daemon thread and waited for: a peer that accepts TCP but
    never answers holds distributed's handshake past its own timeout (120 s and more)."""
    import threading

    from distributed import Client

    box: dict = {}

    def make():
        try:
            box["client"] = Client(scheduler, timeout=f"{timeout}s")
        except Exception as e:      # noqa: BLE001 - refused, unreachable, unknown protocol
            box["error"] = e

    from .cluster_log import quiet_loggers

    with quiet_loggers():           # the failed attempts' log lines: the error below says it
        th = threading.Thread(target=make, name="dcmg-connect", daemon=True)
        th.start()
        th.join(timeout + 1.0)
    if "client" not in box:
        why = _one_line(box["error"]) if "error" in box else f"no answer within {timeout:g} s"
        raise InputError(f"--scheduler {scheduler}: cannot reach a Dask scheduler there ({why})")
    client = box["client"]
    try:
        client.wait_for_workers(1, timeout=timeout)
    except Exception:               # noqa: BLE001 - a TimeoutError, or the scheduler went away
        client.close()
        raise InputError(f"--scheduler {scheduler}: the scheduler has no workers (none joined "
                         f"within {timeout:g} s); start workers or use the local cluster") from None
    return client


#: how long a study waits on a cluster without any worker before it stops [s]
NO_WORKERS_S = 60.0


def _run_dask(st: Study, task: dict, pts: list, todo: list[int], conn, workers, chunk,
              record, no_workers_s: float = NO_WORKERS_S) -> None:
    """Run ``todo`` on Dask: on the client ``conn`` (client, None) reached by address, or on a
    local cluster started here; both are closed at the end."""
    from distributed import wait

    client, cluster = conn if conn is not None else _connect(None, workers)
    try:
        n_workers = max(1, sum(client.nthreads().values()) if cluster is None
                        else (workers or os.cpu_count() or 1))
        size = _chunk_size(st, len(todo), n_workers, chunk)
        # the study's data as tasks of their own, under keys unique to this run: the scheduler
        # keeps how to make them, so they survive the death of every worker holding them, and
        # no other study on the same scheduler can see or replace them
        tag = f"{st.digest[:10]}-{uuid.uuid4().hex[:8]}"
        task_f = client.submit(_same, task, key=f"dcmg-study-{tag}", pure=False)
        raw_f = client.submit(_same, st.raw_case, key=f"dcmg-case-{tag}", pure=False)
        futures, chunks = [], {}
        for k in range(0, len(todo), size):
            ids = todo[k:k + size]
            f = client.submit(evaluate, task_f, raw_f, [(i, pts[i]) for i in ids],
                              key=f"dcmg-points-{tag}-{ids[0]}-{len(ids)}", pure=False)
            futures.append(f)
            chunks[f.key] = ids
        lost = []
        pending, alone = set(futures), None
        order = {f.key: k for k, f in enumerate(futures)}
        try:
            while pending:
                try:                            # the cluster's part: its failures are its own
                    rows, pending = _settle(client, wait, pending, order, chunks, task, pts, lost)
                    busy = rows is not None or bool(client.nthreads())
                except (SolverError, KeyboardInterrupt):
                    raise
                except Exception as e:  # noqa: BLE001 - the cluster failed under us
                    raise SolverError(f"the cluster failed ({_one_line(e)[:160]}); the finished "
                                      "points are stored: run again with --resume") from None
                if rows:
                    record(rows)                # a store or progress failure is itself
                if busy:
                    alone = None
                elif alone is None:
                    alone = time.monotonic()
                elif time.monotonic() - alone > no_workers_s:
                    raise SolverError(
                        f"the cluster has had no workers for {no_workers_s:g} s; {len(pending)} "
                        "tasks not run, the finished points are stored: run again with --resume")
        except BaseException:
            _cancel(client, futures)
            raise
        if lost:
            raise SolverError(f"{len(lost)} points were not run (the cluster lost their tasks); "
                              "the others are stored: run again with --resume")
    finally:
        _close((client, cluster))


def _settle(client, wait, pending: set, order: dict, chunks: dict, task: dict, pts: list,
            lost: list) -> tuple[list | None, set]:
    """Wait up to a second for tasks to finish; returns the rows of those that settled (None when
    none did) and the tasks still pending. A finished task whose result went with a dead worker,
    or one rescheduled meanwhile, stays pending; a lost one adds its points to ``lost``."""
    try:
        done, pending = wait(pending, timeout=1.0, return_when="FIRST_COMPLETED")
    except TimeoutError:
        return None, pending
    rows, settled = [], 0
    for f in sorted(done, key=lambda f: order[f.key]):
        if f.status == "finished":
            try:
                rows += f.result(timeout=1.0)
            except TimeoutError:    # its data went with a worker: computed again
                pending.add(f)
                continue
        elif f.status not in ("error", "cancelled"):   # rescheduled meanwhile
            pending.add(f)
            continue
        else:
            err = _task_error(f)
            if err is None:         # lost by the cluster: no row, for a resume
                lost += chunks[f.key]
            else:
                rows += [_failed_row(task, i, pts[i], err) for i in chunks[f.key]]
        f.release()
        settled += 1
    return (rows if settled else None), pending


def _cancel(client, futures) -> None:
    try:
        client.cancel(futures)
    except Exception:               # noqa: BLE001 - the scheduler is gone: nothing to cancel
        pass


def _same(x):
    return x


def _task_error(f) -> str | None:
    """The error a failed chunk's points are recorded with, or None when the chunk was lost
    (cancelled, or its data gone): then its points stay without a row, for a resume. A
    KilledWorker means the chunk killed every worker that ran it
    (``distributed.scheduler.allowed-failures`` + 1 times): that is the points' own failure."""
    if f.status == "cancelled":
        return None
    try:
        exc = f.exception(timeout=5.0)
    except Exception:               # noqa: BLE001 - cancelled or rescheduled meanwhile
        return None
    if "Cancelled" in type(exc).__name__:
        return None
    return f"task failed: {_one_line(exc)}"


def _failed_row(task: dict, pid: int, values: dict, error: str) -> dict:
    row = {"point": int(pid), **{p: encode(values[p], task["param_kinds"][p])
                                 for p in task["params"]}}
    row.update({k: coerce(None, task["metric_kinds"][k]) for k in task["metrics"]})
    row.update({"status": "failed", "error": error, "wall_s": float("nan"), "worker": ""})
    return row
