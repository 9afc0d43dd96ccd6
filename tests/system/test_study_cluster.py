"""`eha study` on real Dask clusters, started as a user starts them: a scheduler and two workers
(`dask scheduler`, `dask worker`, on 127.0.0.1 only) give the rows of the default LocalCluster
bit for bit; a worker SIGKILLed mid-study costs no row and doubles none; an interrupted study
resumed runs only what is missing. The workers pause after a known number of runs (a worker
plugin), so the kill and the Ctrl-C come at a point the test controls."""

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import cloudpickle
import pyarrow.parquet as pq
import pytest
import yaml
from distributed import Client, WorkerPlugin
from distributed.core import Status

from eha_sim.tools.study import stored_rows

EHA = str(Path(sys.executable).with_name("eha"))
DASK = str(Path(sys.executable).with_name("dask"))
RUNS = 30


@pytest.fixture
def study_file(tmp_path):
    path = tmp_path / "mc.yaml"
    path.write_text(yaml.safe_dump({
        "scenario": "step_load", "samples": RUNS, "seed": 7,
        "vary": {"bulk_modulus": {"normal": {"std": 7e7}}, "coulomb_friction": {"uniform": {"pct": 30}}},
        "metrics": ["rise_time_s", "overshoot_pct", "load_deviation_m"],
        "specs": {"load_deviation_m": {"max": 3e-3}}}))
    return path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def cluster(tmp_path):
    """A scheduler and two single-threaded workers on 127.0.0.1; yields (address, workers)."""
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    logs = [open(tmp_path / f"{n}.log", "w") for n in ("scheduler", "w1", "w2")]  # noqa: SIM115
    procs = [subprocess.Popen([DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard"], stdout=logs[0], stderr=subprocess.STDOUT)]
    for log, name in zip(logs[1:], ("w1", "w2"), strict=True):
        procs.append(subprocess.Popen(
            [DASK, "worker", address, "--nthreads", "1", "--no-nanny", "--no-dashboard",
             "--memory-limit", "0",  # no memory monitor: it would undo a pause
             "--host", "127.0.0.1", "--name", name], stdout=log, stderr=subprocess.STDOUT))
    try:
        with Client(address, timeout="60s") as c:
            c.wait_for_workers(2, timeout=60)
        yield address, procs[1:]
    finally:
        for p in procs[::-1]:
            p.kill()
            p.wait()
        for log in logs:
            log.close()


def eha_study(*args, **kw):
    return subprocess.Popen([EHA, "study", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONFAULTHANDLER": "1"}, **kw)


def ended(proc, timeout: float) -> tuple[str, str]:
    """(stdout, stderr) of `proc` once it has ended; one still running after `timeout` is
    made to print every thread's stack (SIGABRT, faulthandler) and the test fails with it."""
    try:
        return proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGABRT)
        out, err = proc.communicate(timeout=30)
        raise AssertionError(f"still running after {timeout} s:\n{out}\n{err}") from None


def rows_of(out) -> list[dict]:
    rows = sorted(stored_rows(Path(out)), key=lambda r: r["index"])
    return [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]


class PauseAfter(WorkerPlugin):
    """Pauses its worker once it has finished `runs` runs (one it started meanwhile still
    finishes): the study stands still at a point the test knows, whatever the machine's speed."""

    name = "pause-after"

    def __init__(self, runs: int) -> None:
        self.runs = runs

    def setup(self, worker) -> None:
        self.worker, self.done = worker, 0

    def transition(self, key, start, finish, **kwargs) -> None:
        if start == "executing" and finish == "memory":
            self.done += 1
            if self.done == self.runs:  # not inside the state machine's own transition
                self.worker.loop.add_callback(setattr, self.worker, "status", Status.paused)


cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers cannot import tests


def paused_study(client, timeout=120.0) -> dict[str, int]:
    """Wait until every worker paused with nothing running and the study's client has taken
    every result (the scheduler holds none); the runs each worker finished, by name."""
    deadline = time.monotonic() + timeout
    while True:
        state = client.run(lambda dask_worker: (dask_worker.name, dask_worker.status.name,
                                                dask_worker.state.executing_count,
                                                dask_worker.plugins["pause-after"].done))
        held = client.run_on_scheduler(lambda dask_scheduler: sum(
            ts.state == "memory" for ts in dask_scheduler.tasks.values()))
        if all(s == "paused" and running == 0 for _, s, running, _ in state.values()) and not held:
            return {name: done for name, _, _, done in state.values()}
        assert time.monotonic() < deadline, (state, held)
        time.sleep(0.05)


@pytest.fixture
def pausing(cluster):
    """The cluster with PauseAfter(5) on each worker: (address, workers, client)."""
    address, workers = cluster
    with Client(address, timeout="60s") as client:
        client.register_plugin(PauseAfter(5))
        yield address, workers, client


def test_an_external_cluster_gives_the_local_rows_bit_for_bit_and_survives_a_killed_worker(
        tmp_path, study_file, pausing):
    address, workers, client = pausing
    with socket.socket() as taken:  # the dashboard's port, held by another cluster, say
        with contextlib.suppress(OSError):  # already held: the same test
            taken.bind(("127.0.0.1", 8787))
            taken.listen()
        local = eha_study(study_file, "--out", tmp_path / "local")
        out, err = ended(local, 300)
    assert local.returncode == 0, err
    assert "8787" not in err and "already in use" not in err, err
    assert f"{RUNS} runs ({RUNS} run now" in out
    remote = eha_study(study_file, "--out", tmp_path / "remote", "--scheduler", address)
    done = paused_study(client)
    assert done["w1"] >= 5 and done["w2"] >= 5  # each has run some; the rest is to come
    workers[0].send_signal(signal.SIGKILL)  # mid-study: its runs go to the other worker
    workers[0].wait()
    client.run(lambda dask_worker: setattr(dask_worker, "status", Status.running),
               workers=[w for w, info in client.scheduler_info()["workers"].items()
                        if info["name"] == "w2"])
    out, err = ended(remote, 300)
    assert remote.returncode == 0, err
    assert f"({RUNS} run now" in out
    rows = rows_of(tmp_path / "remote")
    assert [r["index"] for r in rows] == list(range(RUNS))  # none lost
    assert pq.read_table(tmp_path / "remote" / "runs" / "all.parquet").num_rows == RUNS  # none twice
    assert rows == rows_of(tmp_path / "local")  # the same inputs, the same metrics, to the bit


def test_an_interrupted_study_resumes_with_only_the_missing_runs(tmp_path, study_file, pausing):
    address, _, client = pausing
    out = tmp_path / "mc"
    first = eha_study(study_file, "--out", out, "--scheduler", address)
    done = sum(paused_study(client).values())
    first.send_signal(signal.SIGINT)  # Ctrl-C while the cluster stands still
    _, err = ended(first, 60)
    stored = len(stored_rows(out))
    assert stored == done and 10 <= done < RUNS  # every run that finished, none more
    assert first.returncode == 130 and "Traceback" not in err, err
    assert f"interrupted, {done} of {RUNS} runs stored" in err and "runs the rest" in err, err
    again = eha_study(study_file, "--out", out, "--workers", "2")  # on a cluster of its own
    text, err = ended(again, 300)
    assert again.returncode == 0, err
    assert f"{stored} stored, {RUNS - stored} to run" in text
    assert f"({RUNS - stored} run now, {stored} stored before" in text
    assert [r["index"] for r in rows_of(out)] == list(range(RUNS))
    assert [p.name for p in (out / "runs").iterdir()] == ["all.parquet"]  # compacted at the end


def test_a_bad_study_file_exits_2_with_the_key_and_the_rule(tmp_path):
    path = tmp_path / "bad.yaml"
    for doc, words in (({"scenario": "step_load", "samples": 0, "vary": {"kp": {"grid": [1.0]}},
                         "metrics": ["rise_time_s"]}, "samples=0: must be a whole number >= 1"),
                       ({"scenario": "step_load", "samples": 2, "vary": {"kp": {"normal": {"std": -5}}},
                         "metrics": ["rise_time_s"]}, "vary.kp.normal: must be {std: a number >= 0}")):
        path.write_text(yaml.safe_dump(doc))
        r = subprocess.run([EHA, "study", str(path), "--out", str(tmp_path / "o")],
                           capture_output=True, text=True, timeout=120, env=os.environ)
        assert r.returncode == 2 and words in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_a_ctrl_c_before_the_runs_says_so_without_a_traceback(tmp_path, study_file):
    """Ctrl-C during the nominal run (a long one, so that the signal lands in it). The study
    starts with SIGINT at its default, as from a terminal: a background job (`make test &`)
    passes SIGINT on ignored, and Python then raises no KeyboardInterrupt."""
    doc = yaml.safe_load((Path(__file__).parents[2] / "config" / "scenarios.yaml").read_text())
    scenarios = tmp_path / "long.yaml"
    scenarios.write_text(yaml.safe_dump({"step_load": {**doc["step_load"], "duration": 600.0}}))
    proc = eha_study(study_file, "--out", tmp_path / "o", "--scenarios", scenarios,
                     preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    assert "the nominal run" in proc.stdout.readline()
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    _, err = ended(proc, 60)
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert "interrupted, 0 runs stored" in err and "runs the rest" in err, err
