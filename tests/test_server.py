"""The resident server (`winded server`, winded.cli.server) and both launchers, the Python one
(winded.launcher, run as `python -m winded`) and the native one (runtime/launcher/, built by
winded.native_launcher): real processes on a real Unix socket, in a private runtime directory of
this test module.  Each check of a launcher runs for both (the `launcher` fixture)."""
from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from conftest import MOCAP, REPO, WAIT_DEADLINE_S as DEADLINE_S, wait_for  # waited for, never slept on
from runtime_support import native_launcher

CLIP = MOCAP / "cmu_iclone" / "002_03.bvh"


def _env(runtime: str, **extra) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO / "src") + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env["XDG_RUNTIME_DIR"] = runtime
    env.pop("WINDED_SERVER", None)
    env.update(extra)
    return env


def _winded(env, *args, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "winded", *map(str, args)], env=env, capture_output=True,
                          timeout=DEADLINE_S, **kw)


LAUNCHERS = ("python", "native")


def _command(kind: str, *args) -> list[str]:
    """`winded ARGS` through the Python launcher (python -m winded) or the native one."""
    head = [sys.executable, "-m", "winded"] if kind == "python" else [str(native_launcher())]
    return [*head, *map(str, args)]


@pytest.fixture(params=LAUNCHERS)
def launcher(request) -> str:
    return request.param


def _launch(kind, env, *args, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(_command(kind, *args), env=env, capture_output=True, timeout=DEADLINE_S, **kw)


def _status(env) -> dict | None:
    """The server's own status reply, asked over the socket as the launcher asks it."""
    code = ("import json, sys\nfrom winded import launcher\nr = launcher.request('status')\n"
            "print(json.dumps(r['status'] if r and 'status' in r else None))")
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=DEADLINE_S)
    assert r.returncode == 0, r.stderr
    import json

    return json.loads(r.stdout)


@pytest.fixture(scope="module")
def runtime():
    d = tempfile.mkdtemp(prefix="wdt")  # short: a socket path must fit in 108 bytes
    os.chmod(d, 0o700)
    yield d
    subprocess.run([sys.executable, "-m", "winded", "server", "stop"], env=_env(d), capture_output=True,
                   timeout=DEADLINE_S)
    shutil.rmtree(d, ignore_errors=True)


@pytest.fixture(scope="module")
def server(runtime):
    env = _env(runtime)
    r = _winded(env, "server", "start", text=True)
    assert r.returncode == 0, r.stderr
    assert "started" in r.stdout or "already running" in r.stdout
    st = _status(env)
    assert st is not None and st["path"] == str(REPO / "src")
    return env


def _served(env) -> int:
    return _status(env)["served"]


@pytest.mark.parametrize("fmt", ["csv", "json"])
def test_animate_through_the_server_is_byte_identical(server, tmp_path, fmt, launcher):
    off = dict(server, WINDED_SERVER="off")
    n0 = _served(server)
    a = _launch(launcher, server, "animate", CLIP, "--format", fmt, "-o", tmp_path / "served")
    assert _served(server) == n0 + 1  # the server ran it (not a silent fallback)
    b = _launch(launcher, off, "animate", CLIP, "--format", fmt, "-o", tmp_path / "here")
    assert _served(server) == n0 + 1  # WINDED_SERVER=off: in this process
    assert (a.returncode, a.stdout, a.stderr) == (b.returncode, b.stdout.replace(b"here", b"served"),
                                                  b.stderr.replace(b"here", b"served"))
    assert a.returncode == 0 and b"wrote" in a.stdout
    files = sorted(p.name for p in (tmp_path / "served").iterdir())
    assert files == sorted(p.name for p in (tmp_path / "here").iterdir()) and files
    for name in files:
        assert (tmp_path / "served" / name).read_bytes() == (tmp_path / "here" / name).read_bytes(), name


def test_relative_paths_umask_and_environment_are_the_callers(server, tmp_path, launcher):
    """The child works in the caller's directory, with its umask and environment."""
    sub = tmp_path / "work"
    sub.mkdir()
    n0 = _served(server)
    r = _launch(launcher, server, "animate", CLIP, "--format", "csv", "-o", "rel", cwd=sub,
                preexec_fn=lambda: os.umask(0o077))
    assert r.returncode == 0, r.stderr
    assert _served(server) == n0 + 1
    out = sub / "rel" / "winded.csv"
    assert out.stat().st_size > 0
    assert out.stat().st_mode & 0o077 == 0  # the caller's umask 077, not the server's


def test_bad_input_exit_2_one_line(server, tmp_path, launcher):
    n0 = _served(server)
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 zero\n")
    r = _launch(launcher, server, "animate", bad, "--format", "csv", "-o", tmp_path / "o", text=True)
    assert _served(server) == n0 + 1
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert lines[-1].startswith("winded: error: ") and str(bad) in lines[-1], r.stderr
    assert "Traceback" not in r.stderr
    here = _launch(launcher, dict(server, WINDED_SERVER="off"), "animate", bad, "--format", "csv", "-o",
                   tmp_path / "o", text=True)
    assert (here.returncode, here.stderr) == (r.returncode, r.stderr)
    # typer's own errors too (not the quick path)
    r = _launch(launcher, server, "animate", CLIP, "--format", "csv", "--no-such-option", text=True)
    here = _launch(launcher, dict(server, WINDED_SERVER="off"), "animate", CLIP, "--format", "csv",
                   "--no-such-option", text=True)
    assert r.returncode == here.returncode == 2 and r.stderr == here.stderr and "--no-such-option" in r.stderr


def test_pipes_and_terminals_are_the_callers(server, tmp_path, launcher):
    """stdout to a pipe here, stderr to a terminal (a pty): the child sees what the caller has.
    On a terminal the progress is rich's (cursor control sequences); off one, plain lines."""
    import pty

    def run(env):
        master, slave = pty.openpty()
        try:
            p = subprocess.Popen(_command(launcher, "animate", CLIP, "--format", "csv", "-o", tmp_path / "t"),
                                 env=env, stdout=subprocess.PIPE, stderr=slave)
            os.close(slave)
            chunks = []
            while True:
                try:
                    b = os.read(master, 65536)
                except OSError:  # EIO: every writer closed the terminal
                    break
                if not b:
                    break
                chunks.append(b)
            out, _ = p.communicate(timeout=DEADLINE_S)
            return p.returncode, out, b"".join(chunks)
        finally:
            os.close(master)

    n0 = _served(server)
    code, out, tty = run(server)
    assert _served(server) == n0 + 1
    code_here, out_here, tty_here = run(dict(server, WINDED_SERVER="off"))
    assert code == code_here == 0
    assert out == out_here and b"wrote" in out
    assert b"\x1b[" in tty and b"\x1b[" in tty_here  # rich drew on the terminal in both


def test_concurrent_requests(server, tmp_path):
    n0 = _served(server)
    procs = [subprocess.Popen(_command(LAUNCHERS[i % 2], "animate", CLIP, "--format", "csv", "-o", tmp_path / f"c{i}"),
                              env=server, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
             for i in range(4)]
    results = [p.communicate(timeout=DEADLINE_S) for p in procs]
    assert [p.returncode for p in procs] == [0] * 4, results
    assert _served(server) == n0 + 4
    first = (tmp_path / "c0" / "winded.csv").read_bytes()
    assert first and all((tmp_path / f"c{i}" / "winded.csv").read_bytes() == first for i in range(1, 4))


def test_launcher_imports_no_numpy(server, tmp_path):
    n0 = _served(server)
    code = ("import sys\nsys.argv = ['winded'] + sys.argv[1:]\nfrom winded.launcher import main\n"
            "try:\n    main()\nexcept SystemExit as e:\n    code = e.code\n"
            "print('EXIT', code, 'IMPORTED', sorted(sys.modules))")
    r = subprocess.run([sys.executable, "-c", code, "animate", str(CLIP), "--format", "csv", "-o",
                        str(tmp_path / "o")], env=server, capture_output=True, text=True, timeout=DEADLINE_S)
    assert r.returncode == 0, r.stderr
    head, _, mods = r.stdout.rpartition("IMPORTED ")
    assert head.split()[-2:] == ["EXIT", "0"]
    names = set(eval(mods))  # the list of module names the probe printed
    assert not names & {"numpy", "winded.cli", "winded.pipeline", "typer"}, sorted(names)
    assert _served(server) == n0 + 1 and (tmp_path / "o" / "winded.csv").stat().st_size > 0


def test_signals_reach_the_child(server, tmp_path, launcher):
    """Ctrl+C (SIGINT) and SIGTERM of the caller stop `winded live` in the child as they stop it
    in-process: the same exit status and its closing summary; the child is gone after."""
    def run(env, signum):
        p = subprocess.Popen(_command(launcher, "live", "--in", "ws://127.0.0.1:0", "--out", "ws://127.0.0.1:0"),
                             env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        first = p.stderr.readline()  # "winded live: listening on ..." once it runs
        assert b"listening" in first, first
        p.send_signal(signum)
        _, err = p.communicate(timeout=DEADLINE_S)  # a signal that did not reach the child: a timeout
        return p.returncode, b"frames in 0" in err

    off = dict(server, WINDED_SERVER="off")
    for signum in (signal.SIGINT, signal.SIGTERM):
        n0 = _served(server)
        served = run(server, signum)
        assert _served(server) == n0 + 1
        wait_for(lambda: _status(server)["running"] == 0, "the child to end")
        assert served == run(off, signum) and served[1], signum


def test_a_server_of_another_version_is_not_used(server, tmp_path, launcher):
    """The server refuses a caller whose key (version, checkout, interpreter) or interpreter
    environment differs; the launcher then runs the command itself."""
    from winded import launcher as L

    code = ("from winded import launcher as L\ns = L.connect()\n"
            "key = dict(L.server_key(), version='0.0.0-other')\n"
            "L.send_message(s, 'status', repr({'key': key}))\nprint(L.recv_message(s)[:2])")
    r = subprocess.run([sys.executable, "-c", code], env=server, capture_output=True, text=True, timeout=DEADLINE_S)
    assert r.returncode == 0, r.stderr
    assert "refused" in r.stdout and "version" in r.stdout
    n0 = _served(server)
    other = dict(server, PYTHONHASHSEED="7")  # read at interpreter start: another environment
    a = _launch(launcher, other, "animate", CLIP, "--format", "csv", "-o", tmp_path / "o")
    assert a.returncode == 0 and (tmp_path / "o" / "winded.csv").stat().st_size > 0
    assert _served(server) == n0  # ran in the caller's process
    assert L.startup_environment(other) != L.startup_environment(server)


def test_a_native_launcher_built_for_another_version_still_uses_the_server(server, tmp_path, monkeypatch):
    """A native launcher built before winded's version changed finds no socket of its own key;
    the Python entry it runs then looks for a server of the current key, and uses it."""
    from winded import launcher as L
    from winded import native_launcher as NL

    key = L.server_key()
    monkeypatch.setattr(L, "server_key", lambda: dict(key, version="0.0.0-built-before"))
    stale = NL.build(tmp_path / "winded")
    monkeypatch.undo()
    n0 = _served(server)
    a = subprocess.run([str(stale), "animate", CLIP, "--format", "csv", "-o", tmp_path / "o"], env=server,
                       capture_output=True, timeout=DEADLINE_S)
    assert a.returncode == 0 and (tmp_path / "o" / "winded.csv").stat().st_size > 0, a.stderr
    assert _served(server) == n0 + 1  # the server of the current key ran it


def test_status_stop_and_stale_socket_fallback(tmp_path):
    """A killed server leaves its socket behind: callers run in-process, silently; a new
    server starts over it; stop ends it and removes the socket; status says so (exit 3)."""
    d = tempfile.mkdtemp(prefix="wds")
    try:
        os.chmod(d, 0o700)
        env = _env(d)
        r = _winded(env, "server", "status", text=True)
        assert r.returncode == 3 and "not running" in r.stdout
        assert _winded(env, "server", "start").returncode == 0
        r = _winded(env, "server", "status", text=True)
        st = _status(env)
        assert r.returncode == 0 and f"pid {st['pid']}" in r.stdout and st["socket"] in r.stdout
        sock = Path(st["socket"])
        assert sock.is_socket() and (sock.parent.stat().st_mode & 0o777) == 0o700

        os.kill(st["pid"], signal.SIGKILL)
        wait_for(lambda: _status(env) is None, "the killed server to stop answering")
        assert sock.is_socket()  # stale: nobody listens
        with socket.socket(socket.AF_UNIX) as s:
            with pytest.raises(ConnectionRefusedError):
                s.connect(str(sock))
        for kind in LAUNCHERS:
            a = _launch(kind, env, "animate", CLIP, "--format", "csv", "-o", tmp_path / "stale")
            b = _launch(kind, dict(env, WINDED_SERVER="off"), "animate", CLIP, "--format", "csv", "-o",
                        tmp_path / "stale")
            assert a.returncode == 0 and (a.stdout, a.stderr) == (b.stdout, b.stderr), kind

        assert _winded(env, "server", "start").returncode == 0  # over the stale socket
        pid = _status(env)["pid"]
        assert pid != st["pid"]
        r = _winded(env, "server", "stop", text=True)
        assert r.returncode == 0 and f"stopped (pid {pid})" in r.stdout
        assert not sock.exists()
        r = _winded(env, "server", "status", text=True)
        assert r.returncode == 3
    finally:
        subprocess.run([sys.executable, "-m", "winded", "server", "stop"], env=_env(d), capture_output=True,
                       timeout=DEADLINE_S)
        shutil.rmtree(d, ignore_errors=True)


def test_a_runtime_directory_open_to_others_is_not_used(tmp_path):
    d = tempfile.mkdtemp(prefix="wdo")
    try:
        os.chmod(d, 0o700)
        os.mkdir(os.path.join(d, "winded"), 0o755)  # not private
        os.chmod(os.path.join(d, "winded"), 0o755)
        env = _env(d)
        r = _winded(env, "server", "start", text=True)
        assert r.returncode == 1 and r.stderr.startswith("winded: error: ") and "private" in r.stderr
        for kind in LAUNCHERS:
            a = _launch(kind, env, "animate", CLIP, "--format", "csv", "-o", tmp_path / kind)
            assert a.returncode == 0 and (tmp_path / kind / "winded.csv").stat().st_size > 0, kind
    finally:
        shutil.rmtree(d, ignore_errors=True)


def test_auto_starts_a_server_and_runs_this_call_here(tmp_path, launcher):
    """WINDED_SERVER=auto: no server answers, so this call runs in its own process and a
    server starts in the background; the next call goes to it."""
    d = tempfile.mkdtemp(prefix="wda")
    try:
        os.chmod(d, 0o700)
        env = _env(d, WINDED_SERVER="auto")
        a = _launch(launcher, env, "animate", CLIP, "--format", "csv", "-o", tmp_path / "a")
        assert a.returncode == 0 and (tmp_path / "a" / "winded.csv").stat().st_size > 0
        st = wait_for(lambda: _status(env), "the auto-started server")
        assert st["idle_timeout_s"] > 0
        b = _launch(launcher, env, "animate", CLIP, "--format", "csv", "-o", tmp_path / "b")
        assert b.returncode == 0 and wait_for(lambda: _status(env)["served"] == 1, "the second call served")
        assert (tmp_path / "a" / "winded.csv").read_bytes() == (tmp_path / "b" / "winded.csv").read_bytes()
    finally:
        subprocess.run([sys.executable, "-m", "winded", "server", "stop"], env=_env(d), capture_output=True,
                       timeout=DEADLINE_S)
        shutil.rmtree(d, ignore_errors=True)
