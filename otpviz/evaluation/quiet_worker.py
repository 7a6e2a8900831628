"""A Dask worker preload (``distributed.worker.preload``) for otpviz's local workers: SIGINT
ignored once a worker runs. A terminal's Ctrl-C goes to its whole process group; the otpviz
process cancels the tasks and closes the cluster, and each worker would otherwise print Dask's
KeyboardInterrupt tracebacks (some 35 lines each). Ignoring SIGINT in this process while the
workers start would cover their start too, but would lose a Ctrl-C pressed then."""

import signal


def dask_setup(worker) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
