"""Faults of a Dask run (addon/render/dask_farm.py): a signal, a lost scheduler, a worker
that dies on every try. Each ends the run in one line, never a hang or a traceback."""

from __future__ import annotations

import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import pytest
from test_cancel import STOP_WITHIN_S, start, stop, wait_for

from helpers import COLORS, SAMPLE

pytestmark = [pytest.mark.render, pytest.mark.farm]

SLOW = ["--size", "400", "400", "--samples", "64"]


def _ours(tmp_path: Path) -> list[int]:
    """The processes still running whose environment names this test's folder (render
    worker processes, Dask workers and their nannies)."""
    found = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit() or int(proc.name) == os.getpid():
            continue
        try:
            environ = (proc / "environ").read_bytes()
            state = (proc / "stat").read_text().split(") ", 1)[1][0]
        except (OSError, IndexError):
            continue
        if str(tmp_path).encode() in environ and state != "Z":
            found.append(int(proc.name))
    return found


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_ends_a_dask_run_and_its_render_processes(tmp_path, signum, code):
    """Ctrl-C or SIGTERM during a ``--dask local:2`` turntable: the run ends at once in one
    line, every process of it (the cluster's workers, their render processes) is gone, and no
    partial image or sidecar is left."""
    out = tmp_path / "out" / "turn_{frame}.png"
    out.parent.mkdir()
    proc = start(out, tmp_path / "cache", *SLOW, "--turntable", "4", "--dask", "local:2")
    wait_for(proc, r"converting", timeout=120)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not any(
        "addon.render.workers" in (Path(f"/proc/{p}/cmdline").read_bytes().decode(errors="replace"))
        for p in _ours(tmp_path)
    ):
        time.sleep(0.2)
    time.sleep(3.0)  # the render processes are inside Cycles
    returncode, took, err = stop(proc, signum)
    assert returncode == code, err
    assert took < STOP_WITHIN_S + 1.0, f"stopped {took:.1f} s after the signal"
    lines = [line for line in err.splitlines() if line.strip()]
    stopped = r"label-volumes: (terminated \(SIGTERM\)|interrupted \(Ctrl-C\))"
    assert re.fullmatch(stopped + r"; 0 images finished: run the same command again to go on",
                        lines[-1])  # fmt: skip
    assert "Traceback" not in err and "ERROR" not in err and "Warning" not in err, err
    time.sleep(1.0)
    assert _ours(tmp_path) == []
    assert list(out.parent.iterdir()) == []


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_lost_scheduler_ends_the_run_saying_what_is_done(tmp_path):
    """The scheduler of a ``tcp://`` cluster is killed once the first frame is written: the
    run ends within seconds in one line (how many frames are finished, how to go on), exit
    code 1, no traceback; the frames finished stay."""
    env = dict(os.environ, LABEL_VOLUMES_CACHE=str(tmp_path / "cache"))
    address = f"tcp://127.0.0.1:{_free_port()}"
    dask = [sys.executable, "-m"]
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": env}
    scheduler = subprocess.Popen([*dask, "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                                  "--port", address.rsplit(":", 1)[1], "--no-dashboard"],
                                 **quiet)  # fmt: skip
    worker = subprocess.Popen([*dask, "distributed.cli.dask_worker", address, "--nthreads",
                               "1", "--nworkers", "1", "--no-dashboard"], **quiet)  # fmt: skip
    try:
        out = tmp_path / "turn_{frame}.png"
        cmd = [sys.executable, "-m", "label_volumes", "render", str(SAMPLE), "--colors",
               str(COLORS), "-o", str(out), "--size", "48", "48", "--preset", "draft",
               "--turntable", "6", "--dask", address, "--task-frames", "1"]  # fmt: skip
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                env=env)  # fmt: skip
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and not list(tmp_path.glob("turn_*.png.json")):
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.05)
        scheduler.kill()
        killed = time.monotonic()
        _, err = proc.communicate(timeout=60)
        took = time.monotonic() - killed
    finally:
        for p in (scheduler, worker):
            p.kill()
            p.wait()
    assert proc.returncode == 1, err
    assert took < 10.0, f"ended {took:.1f} s after the scheduler was lost"
    finished = len(list(tmp_path.glob("turn_*.png.json")))
    assert finished >= 1
    last = err.strip().splitlines()[-1]
    assert re.fullmatch(
        f"label-volumes: error: lost the connection to the Dask scheduler at {re.escape(address)}"
        r"; (\d) of 6 frames finished: run the same command again to render the rest",
        last,
    ), err
    assert "Traceback" not in err, err


def test_a_worker_dying_on_every_try_is_told_with_what_is_done():
    """Dask's KilledWorker (a task whose worker died on each of its tries) ends the run in
    one line saying how many frames are finished."""
    from distributed.scheduler import KilledWorker

    from label_volumes.addon.render.dask_farm import _ended

    worker = SimpleNamespace(address="tcp://10.0.0.2:4000")  # the scheduler's WorkerState
    line = _ended(KilledWorker("render_task-1", worker, 3), "tcp://h:8786", 3, 10)
    assert line == ("a Dask task's worker died on each of its 4 tries (KilledWorker); 3 of 10 "
                    "frames finished: run the same command again to render the rest")  # fmt: skip


def _tls_config(folder: Path) -> Path:
    """A self-signed certificate for 127.0.0.1 (openssl) and a Dask configuration folder
    (for $DASK_CONFIG) giving it to the scheduler, the workers and clients."""
    cert, key = folder / "cert.pem", folder / "key.pem"
    subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout",
                    str(key), "-out", str(cert), "-days", "2", "-subj", "/CN=localhost",
                    "-addext", "subjectAltName=IP:127.0.0.1"], check=True,
                   capture_output=True)  # fmt: skip
    pair = f"{{cert: {cert}, key: {key}}}"
    (folder / "dask.yaml").write_text(
        "distributed:\n  comm:\n    require-encryption: true\n    tls:\n"
        f"      ca-file: {cert}\n      scheduler: {pair}\n      worker: {pair}\n"
        f"      client: {pair}\n"
    )
    return folder


@pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl for a certificate")
def test_a_tls_scheduler_works_with_dask_s_own_security_configuration(tmp_path):
    """A ``tls://`` scheduler and worker started with a certificate: the render connects
    with the same Dask configuration and renders; without it, one line (exit 2) instead of
    Dask's TypeError traceback."""
    config = _tls_config(tmp_path)
    env = dict(os.environ, LABEL_VOLUMES_CACHE=str(tmp_path / "cache"), DASK_CONFIG=str(config))
    address = f"tls://127.0.0.1:{_free_port()}"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": env}
    scheduler = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler",
                                  "--host", "127.0.0.1", "--port", address.rsplit(":", 1)[1],
                                  "--protocol", "tls", "--no-dashboard"], **quiet)  # fmt: skip
    worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address,
                               "--nthreads", "1", "--no-dashboard"], **quiet)  # fmt: skip
    cmd = [sys.executable, "-m", "label_volumes", "render", str(SAMPLE), "--colors",
           str(COLORS), "-o", str(tmp_path / "t_{frame}.png"), "--size", "32", "32",
           "--preset", "draft", "--turntable", "2", "--dask", address]  # fmt: skip
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=180)
        plain = {k: v for k, v in env.items() if k != "DASK_CONFIG"}
        refused = subprocess.run(
            [*cmd, "--rerender"], capture_output=True, text=True, env=plain, timeout=60
        )
    finally:
        for p in (scheduler, worker):
            p.kill()
            p.wait()
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in tmp_path.glob("t_*.png")) == ["t_0.png", "t_1.png"]
    assert refused.returncode == 2
    assert refused.stderr.strip() == (
        f"label-volumes: error: --dask {address}: Dask's configuration has no TLS settings for "
        "a client (distributed.comm.tls.ca-file and client cert and key: see the README's "
        "'Splitting the work')"
    )
