"""Where a cluster's own output goes while a study runs on Dask: into ``cluster.log`` in the study
directory, not onto the terminal.

Two channels are captured. The loggers of distributed, tornado and asyncio in this process get a
file handler (and stop propagating); and file descriptor 2 is pointed at the log while the local
cluster's processes are started and run, so that what workers, nannies and the multiprocessing
resource tracker print (tracebacks of a killed worker, a ``KeyboardInterrupt`` in each worker on
Ctrl-C, leaked-semaphore warnings) lands there too. This process's own messages (progress, the
one-line error) keep going to the terminal through a duplicate of the original descriptor.
After the study those loggers keep writing to the same log (what a client's loop still reports
as it closes lands there, not on the terminal).
"""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

#: the loggers whose records go to the log instead of the terminal
LOGGERS = ("distributed", "tornado", "asyncio")
LOG_NAME = "cluster.log"


@contextmanager
def quiet_loggers(handler: logging.Handler | None = None) -> Iterator[None]:
    """Records of :data:`LOGGERS` to ``handler`` only (None: dropped)."""
    saved = []
    for name in LOGGERS:
        lg = logging.getLogger(name)
        saved.append((lg, lg.handlers[:], lg.propagate))
        lg.handlers = [handler or logging.NullHandler()]
        lg.propagate = False
    try:
        yield
    finally:
        for lg, handlers, propagate in saved:
            lg.handlers, lg.propagate = handlers, propagate


@contextmanager
def captured(directory: Path) -> Iterator[Path]:
    """Send the cluster's output to ``directory/cluster.log`` for the duration (see the module
    docstring); yields the log's path."""
    path = Path(directory) / LOG_NAME
    handler = logging.FileHandler(path, encoding="utf-8", delay=False)
    handler.setFormatter(logging.Formatter("%(asctime)s %(name)s %(levelname)s %(message)s"))
    sys.stderr.flush()
    terminal = os.dup(2)
    old_stderr = sys.stderr
    log_fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
    try:
        real = old_stderr.fileno() == 2
    except (AttributeError, OSError, ValueError):   # a test runner's capture: not descriptor 2
        real = False
    try:
        os.dup2(log_fd, 2)
        if real:
            sys.stderr = open(terminal, "w", closefd=False, errors="replace", buffering=1,
                              encoding=old_stderr.encoding or "utf-8")
        with quiet_loggers(handler):
            yield path
    finally:
        # what the cluster's threads still log after the study (a client's loop reporting the
        # cancelled tasks as it closes) goes to the same log, not the terminal
        late = logging.FileHandler(path, encoding="utf-8", delay=True)
        late.setFormatter(handler.formatter)
        for name in LOGGERS:
            lg = logging.getLogger(name)
            lg.handlers, lg.propagate = [late], False
        try:
            sys.stderr.flush()
        finally:
            sys.stderr = old_stderr
            os.dup2(terminal, 2)
            os.close(terminal)
            os.close(log_fd)
            handler.close()
