"""Episodes on a Dask cluster: the tuners stay here, their batches of episodes go to the workers.

>>> from puma_env.distributed import connect
>>> with connect("tcp://scheduler:8786") as cluster:      # or "local:4" to try it on this machine
...     run = puma_env.tune("ga", "circle", cluster=cluster)

Needs the `cluster` extra (Dask distributed). Operating a cluster, TLS and the
dashboard: docs/cluster.md.
"""

from puma_env.distributed.cluster import Cluster, cluster_for, connect, scheduler_address
from puma_env.distributed.errors import ClusterError, SchedulerLost, WorkerRefused

__all__ = ["Cluster", "ClusterError", "SchedulerLost", "WorkerRefused", "cluster_for", "connect",
           "scheduler_address"]
