"""Episodes on a real Dask cluster (scheduler and worker processes on 127.0.0.1): equal to local runs bit for bit.

Every cluster a test starts is closed when the test ends, passed or failed,
and every worker process it started is then ended by its own pid if it is
still alive.
"""

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

distributed = pytest.importorskip("distributed", reason="the cluster tests need the 'cluster' extra (Dask)")
psutil = pytest.importorskip("psutil", reason="the cluster tests need the 'cluster' extra (Dask brings psutil)")

import puma_env  # noqa: E402
from puma_env.cli import main  # noqa: E402
from puma_env.distributed import ClusterError, SchedulerLost, WorkerRefused, connect, scheduler_address  # noqa: E402
from puma_env.distributed.cluster import THREADS_REFRESH  # noqa: E402
from puma_env.episodes.engine import Episode  # noqa: E402
from puma_env.episodes.gains import TABLE1_GAINS, gain_bounds, untuned_gains  # noqa: E402
from puma_env.reproduction.tuning import tune  # noqa: E402
from tuners import read_checkpoint  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
LOOPBACK = "127.0.0.1"
NO_OPEN_PORT = f"{LOOPBACK}:0"
"""Where the schedulers' and workers' HTTP servers listen in these tests (Dask's default is every interface)."""
SHORT = {"duration": 0.5}
"""Half-second paths: every test episode is short."""


def _processes(pids):
    """The processes with these pids, remembered with their start time (so a reused pid is never ended)."""
    found = set()
    for pid in pids:
        try:
            found.add(psutil.Process(pid))
        except psutil.NoSuchProcess:
            pass
    return found


def _end(processes):
    """End each of these processes that is still alive, by its own pid."""
    for process in processes:
        try:
            if process.is_running():
                process.kill()
        except psutil.NoSuchProcess:
            pass


def _worker_processes(local):
    return _processes(nanny.process.pid for nanny in local.workers.values() if nanny.process and nanny.process.pid)


@pytest.fixture(scope="module")
def local_cluster():
    """A LocalCluster of 2 worker processes with 1 thread each, on loopback only."""
    local = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host=LOOPBACK,
                                     dashboard_address=NO_OPEN_PORT)
    seen = set()
    try:
        seen |= _worker_processes(local)
        yield local, seen
    finally:
        seen |= _worker_processes(local)
        local.close()
        _end(seen)


@pytest.fixture
def cluster(local_cluster):
    """A connection to the shared LocalCluster (the version check registered), closed after the test."""
    with connect(local_cluster[0].scheduler_address) as connected:
        connected.client.wait_for_workers(2, timeout=60)
        yield connected


def _random_gains(n, seed):
    lower, upper = gain_bounds()
    return np.random.default_rng(seed).uniform(lower, upper, (n, 18))


def _assert_same_result(a, b):
    for name, value in a.__dict__.items():
        np.testing.assert_array_equal(value, getattr(b, name), err_msg=name)


def test_evaluate_on_the_cluster_equals_local_bit_for_bit(cluster):
    k0 = untuned_gains()
    unstable = np.concatenate([30 * k0[:12], 3 * k0[12:]])   # kp, ki at 10x the box: diverges at t ~ 0.1 s
    gains = np.vstack([_random_gains(9, seed=1), unstable])
    for trajectory, disturbance in [("circle", False), ("butterfly", True)]:
        episode = Episode(trajectory=trajectory, disturbance=disturbance, **SHORT)
        here = episode.run(gains)
        there = episode.run(gains, cluster=cluster)
        _assert_same_result(there, here)
        assert there.diverged.tolist() == [False] * 9 + [True]
    one = Episode(trajectory="circle", **SHORT)
    _assert_same_result(one.run(TABLE1_GAINS, cluster=cluster), one.run(TABLE1_GAINS))


def test_bad_gains_on_the_cluster_raise_the_local_error(cluster):
    with pytest.raises(ValueError, match="gains"):
        Episode(trajectory="circle", **SHORT).run(-untuned_gains(), cluster=cluster)


def _wait_for_iterations(out, count, runner, deadline):
    """Until the running tuning run in `out` has checkpointed `count` iterations (or ended, or time is up)."""
    checkpoint = out / "checkpoint.jsonl"
    while runner.is_alive() and time.time() < deadline:
        if checkpoint.exists() and len(read_checkpoint(checkpoint).iterations) >= count:
            return
        time.sleep(0.01)


def _run_files(out):
    summary = json.loads((out / "gains.json").read_text())
    with open(out / "history.csv") as fh:
        history = [row[:4] for row in csv.reader(fh)]   # every column but the wall time
    return summary["gains"], summary["itse"], summary["scenarios"], history


@pytest.mark.parametrize(("method", "budget"), [("ga", {"generations": 3}), ("cma", {"max_evals": 48})])
def test_tuning_on_the_cluster_writes_the_local_run_bit_for_bit(cluster, tmp_path, method, budget):
    tune(method, "circle", seed=4, out=tmp_path / "cluster", quiet=True, cluster=cluster, **budget, **SHORT)
    tune(method, "circle", seed=4, out=tmp_path / "local", quiet=True, **budget, **SHORT)
    there, here = _run_files(tmp_path / "cluster"), _run_files(tmp_path / "local")
    assert there == here
    assert len(there[3]) == 1 + (3 if method == "ga" else 4)   # header, one row per iteration


def test_a_worker_killed_mid_run_is_replaced_and_the_result_is_unchanged(local_cluster, cluster, tmp_path):
    seen = local_cluster[1]
    out = tmp_path / "cluster"
    outcome = {}

    def run():
        try:
            outcome["run"] = tune("ga", "circle", seed=8, generations=4, out=out, quiet=True, cluster=cluster,
                                  **SHORT)
        except BaseException as err:  # reported by the assertion below
            outcome["error"] = err

    pids = cluster.client.run(os.getpid)
    seen |= _processes(pids.values())
    victim, pid = sorted(pids.items())[0]
    runner = threading.Thread(target=run)
    runner.start()
    try:
        deadline = time.time() + 120
        _wait_for_iterations(out, 1, runner, deadline)
        while not cluster.client.processing(workers=[victim]).get(victim) and time.time() < deadline:
            time.sleep(0.001)
        assert runner.is_alive(), "the run ended before a worker could be killed"
        os.kill(pid, signal.SIGKILL)
    finally:
        runner.join(timeout=300)
    assert "error" not in outcome, outcome.get("error")
    assert pid not in cluster.client.run(os.getpid).values(), "the killed worker must have been replaced"
    seen |= _processes(cluster.client.run(os.getpid).values())
    tune("ga", "circle", seed=8, generations=4, out=tmp_path / "local", quiet=True, **SHORT)
    assert _run_files(out) == _run_files(tmp_path / "local")


def _fake_project(root, init):
    """A directory that, first on PYTHONPATH, stands for another install of the project."""
    (root / "puma_env").mkdir(parents=True)
    (root / "puma_env" / "__init__.py").write_text(init)
    return root


def _start_worker(address, pythonpath, cwd, port=None):
    """A `dask worker` process (no nanny: one pid) whose imports come first from `pythonpath`, listening on `port`
    (default: any free one)."""
    env = {**os.environ, "PYTHONPATH": str(pythonpath)}
    fixed = [] if port is None else ["--worker-port", str(port)]
    return subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
                             "--no-nanny", "--dashboard-address", NO_OPEN_PORT, "--host", LOOPBACK, *fixed],
                            env=env, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


OTHER_VERSION = '__version__ = "0.0.0-other"\n'
NOT_INSTALLED = 'raise ModuleNotFoundError("No module named \'puma_env\'", name="puma_env")\n'


@pytest.mark.parametrize(("init", "says"), [
    (OTHER_VERSION, f"puma560-mujoco 0.0.0-other here, {puma_env.__version__} on the client"),
    (NOT_INSTALLED, f"the project puma560-mujoco {puma_env.__version__} is not installed here"),
])
def test_a_mismatched_worker_is_refused_at_connect_with_the_reason(tmp_path, init, says):
    fake = _fake_project(tmp_path / "fake", init)
    scheduler = distributed.LocalCluster(n_workers=0, host=LOOPBACK, dashboard_address=NO_OPEN_PORT)
    worker = None
    try:
        worker = _start_worker(scheduler.scheduler_address, fake, tmp_path)
        with distributed.Client(scheduler, set_as_default=False) as watcher:
            watcher.wait_for_workers(1, timeout=60)
            with pytest.raises(WorkerRefused, match="refused") as refused:
                connect(scheduler.scheduler_address)
            assert says in str(refused.value)
            assert "\n" not in str(refused.value)
            assert worker.poll() is None, "the worker stays up for the clients whose software it runs"
            _assert_nothing_left_on(watcher)
    finally:
        scheduler.close()
        if worker is not None:
            worker.kill()
            worker.wait()


def test_a_worker_restarted_at_its_address_with_other_software_is_checked_again(tmp_path, caplog):
    """A worker accepted at connect, then replaced at the same host:port (a fixed --worker-port) by one of other
    software, between two looks of the client: the address is the same, the worker is not, and its earlier
    verdict must not carry over."""
    import socket

    with socket.socket() as probe:
        probe.bind((LOOPBACK, 0))
        port = probe.getsockname()[1]
    scheduler = distributed.LocalCluster(n_workers=0, host=LOOPBACK, dashboard_address=NO_OPEN_PORT)
    worker = None
    try:
        worker = _start_worker(scheduler.scheduler_address, ROOT, tmp_path, port)
        with distributed.Client(scheduler, set_as_default=False) as watcher:
            watcher.wait_for_workers(1, timeout=60)
            with connect(scheduler.scheduler_address) as cluster:
                address = next(iter(cluster.workers()))
                assert address.endswith(f":{port}")
                worker.kill()
                worker.wait()
                deadline = time.time() + 60
                while watcher.nthreads() and time.time() < deadline:
                    time.sleep(0.05)
                worker = _start_worker(scheduler.scheduler_address, _fake_project(tmp_path / "fake", OTHER_VERSION),
                                       tmp_path, port)
                watcher.wait_for_workers(1, timeout=60)
                assert list(watcher.nthreads()) == [address], "the new worker has the old one's address"
                time.sleep(THREADS_REFRESH)
                deadline = time.time() + 30
                while cluster.workers() and time.time() < deadline:
                    time.sleep(0.05)
                assert cluster.workers() == {}, "the new worker is checked, not taken on the old one's verdict"
                deadline = time.time() + 30
                while "0.0.0-other here" not in caplog.text and time.time() < deadline:
                    cluster.workers()
                    time.sleep(0.05)
                assert "0.0.0-other here" in caplog.text, "and refused for its software"
    finally:
        scheduler.close()
        if worker is not None:
            worker.kill()
            worker.wait()


def _assert_nothing_left_on(client):
    """No plugin and, once released, no task of a client that has gone is left on the scheduler."""
    deadline = time.time() + 10
    while client.run_on_scheduler(lambda dask_scheduler: len(dask_scheduler.tasks)) and time.time() < deadline:
        time.sleep(0.05)
    left = client.run_on_scheduler(lambda dask_scheduler: (
        sorted(name for name in dask_scheduler.worker_plugins if "puma560" in name),
        sorted(map(str, dask_scheduler.tasks))))
    assert left == ([], [])


def test_a_mismatched_worker_joining_later_is_left_out_and_the_run_goes_on(cluster, tmp_path, caplog):
    fake = _fake_project(tmp_path / "fake", OTHER_VERSION)
    worker = _start_worker(cluster.address, fake, tmp_path)
    try:
        cluster.client.wait_for_workers(3, timeout=60)
        time.sleep(THREADS_REFRESH)  # the client asks again which workers there are at its next batch
        episode = Episode(trajectory="circle", **SHORT)
        gains = _random_gains(6, seed=2)
        # A chunk sent to the fake project's worker would fail: it has no puma_env.distributed.
        _assert_same_result(episode.run(gains, cluster=cluster), episode.run(gains))
        # The batch did not wait for the new worker's check; the client takes the answer in when it looks.
        deadline = time.time() + 60
        while "0.0.0-other here" not in caplog.text and time.time() < deadline:
            cluster.workers()
            time.sleep(0.05)
        assert "0.0.0-other here" in caplog.text, "the client logs the refusal"
        assert len(cluster.workers()) == 2 and len(cluster.client.nthreads()) == 3
    finally:
        worker.kill()
        worker.wait()


def _other_project(root):
    """A copy of the project with one source line changed: other software of the same version."""
    for package in ("puma_env", "tuners"):
        shutil.copytree(ROOT / package, root / package, ignore=shutil.ignore_patterns("__pycache__"))
    metrics = root / "puma_env" / "episodes" / "metrics.py"
    metrics.write_text(metrics.read_text() + "\n# another build\n")
    return root


OTHER_CLIENT = """
import sys
import numpy as np
import puma_env
from puma_env.distributed import WorkerRefused, connect
from puma_env.episodes.engine import Episode

try:
    with connect(sys.argv[1]) as cluster:
        result = Episode(trajectory="circle", duration=0.5).run(np.tile(puma_env.untuned_gains(), (4, 1)),
                                                                 cluster=cluster)
        print("ran on", *sorted(cluster.workers()), result.itse[0])
except WorkerRefused as err:
    print("refused:", err)
"""


def _other_client(address, other, cwd):
    env = {**os.environ, "PYTHONPATH": str(other)}
    done = subprocess.run([sys.executable, "-c", OTHER_CLIENT, address], capture_output=True, text=True, env=env,
                          cwd=cwd, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout.strip().splitlines()[-1]


def test_clients_with_other_software_run_only_on_their_own_workers(cluster, tmp_path):
    other = _other_project(tmp_path / "other")
    said = _other_client(cluster.address, other, tmp_path)
    assert said.startswith("refused:") and "sources" in said and "on the client" in said
    _assert_nothing_left_on(cluster.client)
    episode = Episode(trajectory="circle", **SHORT)
    gains = _random_gains(4, seed=5)
    _assert_same_result(episode.run(gains, cluster=cluster), episode.run(gains))   # a correct client after it
    worker = _start_worker(cluster.address, other, tmp_path)
    try:
        cluster.client.wait_for_workers(3, timeout=60)
        own = (set(cluster.client.nthreads()) - set(cluster.workers())).pop()
        said = _other_client(cluster.address, other, tmp_path)
        assert said.startswith(f"ran on {own} "), said
        _assert_same_result(episode.run(gains, cluster=cluster), episode.run(gains))
        assert own not in cluster.workers()
    finally:
        worker.kill()
        worker.wait()


def test_a_batch_without_workers_ends_in_one_line_after_its_timeout(tmp_path):
    scheduler = distributed.LocalCluster(n_workers=0, host=LOOPBACK, dashboard_address=NO_OPEN_PORT)
    try:
        with connect(scheduler.scheduler_address, wait_timeout=0.5) as cluster:
            with pytest.raises(ClusterError, match=r"no worker joined the cluster at .* within 0.5 s") as ended:
                Episode(trajectory="circle", **SHORT).run(untuned_gains(), cluster=cluster)
            assert "\n" not in str(ended.value)
    finally:
        scheduler.close()


def test_worker_side_episodes_are_closed_when_the_worker_shuts_down():
    from puma_env.distributed import tasks

    local = distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp", host=LOOPBACK,
                                     dashboard_address=NO_OPEN_PORT)
    try:
        with connect(local.scheduler_address) as cluster:
            before = tasks.cached_episodes()
            Episode(trajectory="circle", **SHORT).run(_random_gains(2, seed=6), cluster=cluster)
            Episode(trajectory="butterfly", **SHORT).run(_random_gains(2, seed=6), cluster=cluster)
            assert tasks.cached_episodes() == before + 2
    finally:
        local.close()
    assert tasks.cached_episodes() == 0, "the worker's shutdown closes its episodes"


def _scheduler_address(scheduler_file, deadline):
    """The address a dask-scheduler wrote to its scheduler file, waited for until it parses.

    The scheduler creates the file before it has written it, so an empty or partial file means "not yet".
    """
    while time.time() < deadline:
        try:
            return json.loads(scheduler_file.read_text())["address"]
        except (FileNotFoundError, json.JSONDecodeError, KeyError):
            time.sleep(0.05)
    raise TimeoutError(f"the scheduler wrote no address to {scheduler_file} in time")


def test_a_lost_scheduler_ends_the_run_in_one_line_and_it_resumes_locally(tmp_path):
    scheduler_file = tmp_path / "scheduler.json"
    scheduler = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", LOOPBACK,
                                  "--port", "0", "--dashboard-address", NO_OPEN_PORT,
                                  "--scheduler-file", str(scheduler_file)],
                                 cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    worker = None
    out = tmp_path / "run"
    try:
        deadline = time.time() + 60
        address = _scheduler_address(scheduler_file, deadline)
        worker = _start_worker(address, os.pathsep.join(sys.path), tmp_path)
        with connect(address, timeout=5) as cluster:
            cluster.client.wait_for_workers(1, timeout=60)
            outcome = {}

            def run():
                try:
                    tune("sa", "circle", seed=3, max_evals=400, out=out, quiet=True, cluster=cluster, **SHORT)
                except BaseException as err:  # examined below
                    outcome["error"] = err

            runner = threading.Thread(target=run)
            runner.start()
            _wait_for_iterations(out, 2, runner, deadline)
            assert runner.is_alive(), "the run ended before the scheduler could be stopped"
            os.kill(scheduler.pid, signal.SIGKILL)
            runner.join(timeout=120)
        error = outcome.get("error")
        assert isinstance(error, SchedulerLost), error
        assert isinstance(error, RuntimeError) and "\n" not in str(error)
        assert address in str(error)
        assert len(read_checkpoint(out / "checkpoint.jsonl").iterations) >= 2
    finally:
        for process in [scheduler, *([worker] if worker else [])]:
            process.kill()
            process.wait()
    resumed = tune("sa", "circle", seed=3, max_evals=400, out=out, resume=True, quiet=True, **SHORT)
    whole = tune("sa", "circle", seed=3, max_evals=400, out=tmp_path / "whole", quiet=True, **SHORT)
    np.testing.assert_array_equal(resumed.result.x, whole.result.x)
    assert _run_files(out) == _run_files(tmp_path / "whole")


def test_evaluate_command_on_the_cluster_prints_the_local_scores(cluster, capsys):
    args = ["evaluate", "--gains", "table1", "--trajectory", "circle"]
    main(args)
    here = capsys.readouterr().out
    main([*args, "--scheduler", cluster.address])
    assert capsys.readouterr().out == here


@pytest.fixture
def dask_environment(monkeypatch):
    """Set Dask environment variables for one test; Dask's configuration is read again before and after."""
    import dask

    yield lambda name, value: (monkeypatch.setenv(name, value), dask.config.refresh())
    monkeypatch.undo()
    dask.config.refresh()


def test_commands_honour_dask_scheduler_address_and_fail_in_one_line_when_it_is_unreachable(dask_environment,
                                                                                             capsys):
    unreachable = f"tcp://{LOOPBACK}:9"
    dask_environment("DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT", "1s")
    dask_environment("DASK_SCHEDULER_ADDRESS", unreachable)
    with pytest.raises(SystemExit) as ended:
        main(["evaluate", "--gains", "untuned", "--trajectory", "circle", "--no-disturbance"])
    assert ended.value.code != 0
    message = capsys.readouterr().err.strip().splitlines()[-1]
    assert f"cannot reach the Dask scheduler at {unreachable}" in message


def test_without_a_scheduler_dask_is_never_imported():
    script = ("import sys; from puma_env.cli import main; "
              "main(['evaluate', '--gains', 'untuned', '--trajectory', 'circle', '--no-disturbance']); "
              "print('distributed' in sys.modules)")
    env = {k: v for k, v in os.environ.items() if k != "DASK_SCHEDULER_ADDRESS"}
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, check=True)
    assert done.stdout.splitlines()[-1] == "False"


def test_scheduler_address_comes_from_the_argument_then_dask_config():
    import dask

    with dask.config.set({"scheduler-address": "tcp://10.0.0.1:8786"}):
        assert scheduler_address(None) == "tcp://10.0.0.1:8786"
        assert scheduler_address("local:2") == "local:2"
    with dask.config.set({"scheduler-address": None}):
        assert scheduler_address(None) is None


@pytest.mark.parametrize("address", ["local:0", "local:two", "local:"])
def test_local_cluster_needs_a_positive_worker_count(address):
    with pytest.raises(ValueError, match=f"{address!r}: local:N needs a positive number of workers"):
        connect(address)


def test_cluster_errors_are_runtime_errors():
    assert issubclass(SchedulerLost, ClusterError) and issubclass(WorkerRefused, ClusterError)
    assert issubclass(ClusterError, RuntimeError)


def test_local_n_starts_single_threaded_worker_processes_listening_on_loopback_only():
    workers = set()
    try:
        with connect("local:2") as cluster:
            pids = set(cluster.client.run(os.getpid).values())
            workers |= _processes(pids)
            assert len(pids) == 2 and os.getpid() not in pids
            assert sorted(cluster.client.nthreads().values()) == [1, 1]
            # The scheduler and nannies live in this process, the workers in theirs: every socket they
            # listen on (the scheduler, the dashboard, the nannies, the workers) is on the loopback address.
            listening = [c.laddr for pid in [os.getpid(), *pids]
                         for c in psutil.Process(pid).net_connections("inet") if c.status == psutil.CONN_LISTEN]
            assert len(listening) >= 5
            assert {a.ip for a in listening} == {LOOPBACK}, listening
    finally:
        _end(workers)


def test_reproduce_on_the_cluster_runs_concurrently_to_the_local_results(cluster, tmp_path):
    from puma_env.reproduction.reproduce import Protocol, reproduce

    tiny = Protocol("tiny", seeds=2, ga_generations=1, hybrid_generations=1, evals=24, video_size=(160, 120),
                    video_fps=4)
    # GPS beside two CMA-ES and two per-joint runs, which share NumPy's global random state (the cma
    # package's) and so must not overlap.
    reproduce(tmp_path / "cluster", protocol=tiny, methods=("gps", "cma", "per-joint"), robustness=False,
              videos=False, quiet=True, cluster=cluster)
    runs = sorted(p.name for p in (tmp_path / "cluster" / "runs").iterdir())
    # Beside the methods' runs, the model-based section's two CMA-ES runs (`puma_env.reproduction.model_based`).
    assert runs == ["cma-computed-torque-seed0", "cma-feedforward-seed0", "cma-seed0", "cma-seed1", "gps-seed0",
                    "per-joint-seed0", "per-joint-seed1"]
    for run in runs[2:]:
        method, seed = run.split("-seed")
        tune(tiny.method(method), "circle", seed=int(seed), out=tmp_path / "local" / run, quiet=True,
             **tiny.budget(method))
        assert _run_files(tmp_path / "cluster" / "runs" / run) == _run_files(tmp_path / "local" / run)


def _occupy(client, worker, released):
    """Keep `worker` busy with a task of `client` (another client's) until the file `released` exists."""
    def hold(path):
        while not os.path.exists(path):
            time.sleep(0.05)

    held = client.submit(hold, str(released), workers=[worker], allow_other_workers=False, pure=False)
    deadline = time.time() + 60
    while not client.processing(workers=[worker]).get(worker) and time.time() < deadline:
        time.sleep(0.01)
    return held


def _checks_on(client, worker):
    """The version checks queued or running on `worker` (the client's `check` tasks)."""
    return [key for key in client.processing(workers=[worker])[worker] if str(key).startswith("check-")]


def test_a_batch_never_waits_for_the_version_check_of_a_worker_busy_with_another_client(local_cluster, tmp_path):
    wait_timeout = 30.0
    released = tmp_path / "released"
    episode = Episode(trajectory="circle", **SHORT)
    with distributed.Client(local_cluster[0], set_as_default=False) as other:
        other.wait_for_workers(2, timeout=60)
        free, busy = sorted(other.nthreads())
        held = _occupy(other, busy, released)
        try:
            start = time.monotonic()
            with connect(local_cluster[0].scheduler_address, wait_timeout=wait_timeout) as cluster:
                # Not a timing: a client that waited for the busy worker's check would take wait_timeout here.
                assert time.monotonic() - start < wait_timeout / 2
                assert list(cluster.workers()) == [free]
                for seed in range(3):
                    time.sleep(THREADS_REFRESH)   # so that each batch asks the scheduler again for its workers
                    gains = _random_gains(4, seed=seed)
                    start = time.monotonic()
                    there = episode.run(gains, cluster=cluster)
                    assert time.monotonic() - start < wait_timeout / 2, "the batch waited for the pending check"
                    _assert_same_result(there, episode.run(gains))
                    assert list(cluster.workers()) == [free]
                assert len(_checks_on(cluster.client, busy)) == 1, "a pending check is never sent again"
                released.touch()
                held.result(timeout=60)
                deadline = time.time() + 60
                while busy not in cluster.workers() and time.time() < deadline:
                    time.sleep(0.05)
                assert sorted(cluster.workers()) == [free, busy], "the check answered once the worker was free"
                gains = _random_gains(4, seed=9)
                _assert_same_result(episode.run(gains, cluster=cluster), episode.run(gains))
        finally:
            released.touch()


@pytest.mark.parametrize("joins", [True, False])
def test_a_batch_whose_workers_all_left_goes_to_a_worker_that_joined_since_or_fails_in_one_line(tmp_path, joins):
    scheduler = distributed.LocalCluster(n_workers=0, host=LOOPBACK, dashboard_address=NO_OPEN_PORT)
    started = []
    episode = Episode(trajectory="circle")
    gains = _random_gains(24, seed=7)   # some seconds of episodes on one worker
    try:
        started.append(_start_worker(scheduler.scheduler_address, os.pathsep.join(sys.path), tmp_path))
        with distributed.Client(scheduler, set_as_default=False) as watcher:
            watcher.wait_for_workers(1, timeout=60)
            with connect(scheduler.scheduler_address, wait_timeout=60 if joins else 3) as cluster:
                deadline = time.time() + 60
                while not cluster.workers() and time.time() < deadline:   # a fresh worker's first answer
                    time.sleep(0.05)
                (first,) = cluster.workers()
                outcome = {}

                def run():
                    try:
                        outcome["result"] = episode.run(gains, cluster=cluster)
                    except BaseException as err:  # examined below
                        outcome["error"] = err

                runner = threading.Thread(target=run)
                runner.start()
                try:
                    deadline = time.time() + 60
                    while not watcher.processing(workers=[first]).get(first) and time.time() < deadline:
                        time.sleep(0.01)
                    assert runner.is_alive(), "the batch ended before its worker could leave"
                    started[0].kill()
                    if joins:
                        started.append(_start_worker(scheduler.scheduler_address, os.pathsep.join(sys.path),
                                                     tmp_path))
                finally:
                    runner.join(timeout=300)
                assert not runner.is_alive()
                if joins:
                    assert "error" not in outcome, outcome.get("error")
                    _assert_same_result(outcome["result"], episode.run(gains))
                    assert first not in cluster.workers() and len(cluster.workers()) == 1
                else:
                    error = outcome.get("error")
                    assert isinstance(error, ClusterError), error
                    message = str(error)
                    assert "\n" not in message
                    assert f"left the cluster at {cluster.address} ({first})" in message
                    assert "no worker joined within 3 s" in message
    finally:
        scheduler.close()
        for worker in started:
            worker.kill()
            worker.wait()


def _locked(path):
    """Whether a process (this one included) holds the flock of the lock file `path`."""
    import fcntl

    try:
        fd = os.open(path, os.O_RDONLY)
    except FileNotFoundError:   # the holder removes it when it lets go
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)   # flock locks belong to the open file: closing this one leaves the holder's
    return False


@pytest.fixture
def keyboard_interrupt_on_sigint():
    """SIGINT raises KeyboardInterrupt in the main thread, as in a terminal, whatever handler the test runner's
    process had (a worker of pytest-xdist may not have Python's own)."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@pytest.mark.parametrize("ending", ["a run fails", "Ctrl-C"])
def test_reproduce_on_the_cluster_stops_its_tuning_runs_before_it_unlocks_its_directory(cluster, tmp_path,
                                                                                         monkeypatch, ending,
                                                                                         keyboard_interrupt_on_sigint):
    from puma_env.reproduction import reproduce as reproduction
    from puma_env.reproduction.tuning import TuningStopped
    from puma_env.rundir import LOCK_NAME

    out = tmp_path / "reproduction"
    # Two CMA-ES runs of 8 iterations beside a GPS run that ends the reproduction once they are under way.
    protocol = reproduction.Protocol("short", seeds=2, ga_generations=1, hybrid_generations=1, evals=96,
                                     video_size=(160, 120), video_fps=4)
    real_tune = reproduction.tune
    ended = {}

    def tune_or_end(method, *args, out, stop, **kwargs):
        if out.name.startswith("gps"):
            deadline = time.time() + 120
            while time.time() < deadline and not all(
                    (out.parent / f"cma-seed{s}" / "checkpoint.jsonl").exists()
                    and read_checkpoint(out.parent / f"cma-seed{s}" / "checkpoint.jsonl").iterations
                    for s in range(2)):
                time.sleep(0.01)
            if ending == "a run fails":
                raise RuntimeError("the GPS run fails")
            signal.pthread_kill(threading.main_thread().ident, signal.SIGINT)
            stop.wait(60)
            raise TuningStopped("stopped")
        try:
            return real_tune(method, *args, out=out, stop=stop, **kwargs)
        except BaseException as err:
            ended[out.name] = type(err)
            raise
        finally:
            ended[out.name, "locked"] = _locked(out.parent.parent / LOCK_NAME)

    monkeypatch.setattr(reproduction, "tune", tune_or_end)
    with pytest.raises(RuntimeError if ending == "a run fails" else KeyboardInterrupt) as raised:
        reproduction.reproduce(out, protocol=protocol, methods=("gps", "cma"), robustness=False, videos=False,
                               quiet=True, cluster=cluster)
    assert ending == "Ctrl-C" or str(raised.value) == "the GPS run fails"
    assert [t.name for t in threading.enumerate() if t.name.startswith("tuning-run")] == []
    assert ended == {"cma-seed0": TuningStopped, "cma-seed1": TuningStopped,
                     ("cma-seed0", "locked"): True, ("cma-seed1", "locked"): True}, \
        "each run ends, stopped before it finished, while the reproduction still holds its lock"
    assert not _locked(out / LOCK_NAME)
    for seed in range(2):
        run_dir = out / "runs" / f"cma-seed{seed}"
        assert 1 <= len(read_checkpoint(run_dir / "checkpoint.jsonl").iterations) < 8
        assert not (run_dir / "gains.json").exists()
    if ending == "a run fails":
        run_dir = out / "runs" / "cma-seed1"
        tune(protocol.method("cma"), "circle", seed=1, out=run_dir, resume=True, quiet=True, **protocol.budget("cma"))
        tune(protocol.method("cma"), "circle", seed=1, out=tmp_path / "whole", quiet=True, **protocol.budget("cma"))
        assert _run_files(run_dir) == _run_files(tmp_path / "whole")
