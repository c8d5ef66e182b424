"""What can go wrong on a cluster, as exceptions: the client (`cluster`) and the workers' tasks (`tasks`) raise
them alike."""


class ClusterError(RuntimeError):
    """The cluster cannot run the batch; the message says why, in one line."""


class SchedulerLost(ClusterError):
    """The scheduler went away during a run (its checkpoint stays resumable)."""


class WorkerRefused(ClusterError):
    """No worker runs the client's software: another version of the project, MuJoCo, NumPy, numba or SciPy,
    or no project at all."""
