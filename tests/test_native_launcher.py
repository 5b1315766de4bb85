"""The native `winded` command (runtime/launcher/winded_launcher.c, built by
winded.native_launcher) against the Python launcher (winded.launcher run as pip's console script
runs it), on a real Unix socket: a server of this module that records what each launcher sends
and answers as the real one would (the real server's checks run in tests/test_server.py, for
both launchers).  Both must send the same request (key, arguments, environment as the
interpreter has it, umask, descriptors), and handle every answer the same way: a child's exit
status, its death by a signal, signals passed on, Ctrl+Z, a refusal, a server that hangs up."""
from __future__ import annotations

import ast
import os
import signal
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from conftest import REPO, WAIT_DEADLINE_S as DEADLINE_S, wait_for  # waited for, never slept on
from runtime_support import native_launcher

from winded import launcher as L


# pip's console script for `winded = "winded.launcher:main"` (pip/_vendor/distlib/scripts.py)
CONSOLE_SCRIPT = """#!{python}
# -*- coding: utf-8 -*-
import re
import sys
from winded.launcher import main
if __name__ == '__main__':
    sys.argv[0] = re.sub(r'(-script\\.pyw|\\.exe)?$', '', sys.argv[0])
    sys.exit(main())
"""


@pytest.fixture(scope="module")
def launchers(tmp_path_factory):
    """{"python": the console script, "native": the C program}, both named `winded`."""
    d = tmp_path_factory.mktemp("py")
    script = d / "winded"
    script.write_text(CONSOLE_SCRIPT.format(python=sys.executable))
    script.chmod(0o755)
    return {"python": script, "native": native_launcher()}


def _env(runtime, **extra) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "WINDED_SERVER"}
    env["PYTHONPATH"] = str(REPO / "src") + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env["XDG_RUNTIME_DIR"] = str(runtime)
    env.update(extra)
    return env


class Server:
    """Listens where the real server of this checkout and interpreter would; for each
    connection records the request (its dict, and the fstat of each descriptor) and calls
    answer(conn, request)."""

    def __init__(self, runtime: Path, answer):
        d = runtime / L.RUNTIME_SUBDIR
        d.mkdir(mode=0o700, exist_ok=True)
        self.path = L.socket_path(str(d), L.server_key())
        self.answer = answer
        self.requests: list[dict] = []
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.sock.bind(self.path)
        self.sock.listen(8)
        self.sock.settimeout(0.2)
        self.done = False
        self.errors: list[BaseException] = []
        self.thread = threading.Thread(target=self._loop, daemon=True)
        self.thread.start()

    def _loop(self):
        while not self.done:
            try:
                conn, _ = self.sock.accept()
            except (socket.timeout, OSError):
                continue
            try:
                conn.settimeout(DEADLINE_S)
                kind, payload, fds = L.recv_message(conn, with_fds=True)
                req = ast.literal_eval(payload) if kind == "run" else {"op": kind}
                req["fds"] = [os.fstat(fd) for fd in fds]
                req["peer_uid"] = L.peer_uid(conn)
                for fd in fds:
                    os.close(fd)
                self.requests.append(req)
                self.answer(conn, req)
            except BaseException as e:  # noqa: BLE001 - reported by close()
                self.errors.append(e)
            finally:
                conn.close()

    def close(self):
        self.done = True
        self.thread.join(DEADLINE_S)
        self.sock.close()
        os.unlink(self.path)
        assert not self.errors, self.errors


def exits_with(code: int, signum: int = 0):
    def answer(conn, req):
        L.send_message(conn, "pid", "999999")
        L.send_message(conn, "exit", f"{code} {signum} 0.01")
    return answer


def _run(exe, args, env, **kw):
    return subprocess.run([str(exe), *args], env=env, capture_output=True, timeout=DEADLINE_S, **kw)


BAD_UTF8 = b"caf\xc3\xa9-\xff\xe2\x82-\xed\xa0\x80-\xf4\x90\x80\x80-\xc0\xaf"  # valid, then invalid sequences


@pytest.mark.parametrize("case", ["as is", "no locale variables", "LANG=C", "LC_ALL=C", "LC_CTYPE=C", "bytes",
                                  "PYTHONUTF8=1", "PYTHONUTF8=0", "PYTHONCOERCECLOCALE=0", "PYTHONCOERCECLOCALE=warn"])
def test_both_launchers_send_the_same_request(launchers, tmp_path, case):
    """The request as the server sees it: the same key, arguments, environment (os.environ of a
    new interpreter: PEP 538 coerces a C locale's LC_CTYPE; undecodable bytes become
    surrogates), umask and descriptors (the caller's stdin, stdout, stderr, directory)."""
    runtime = tmp_path / "rt"
    runtime.mkdir(mode=0o700)
    env = _env(runtime)
    args = ["animate", "clip with 'quotes' \\ and \"dq\".bvh", "--format", "csv", "-o", "out\tdir", "?\x01??=",
            "\x85\u2028\U0001F600\x7f"]  # quotes, escapes, a trigraph, C1 and line separators, non-BMP
    if case != "as is":
        for k in [k for k in env if k.startswith("LC_") or k == "LANG"]:
            del env[k]
    if case in ("LANG=C", "LC_ALL=C", "LC_CTYPE=C"):
        k, v = case.split("=")
        env[k] = v
        if k == "LC_CTYPE":
            env["LANG"] = "C.UTF-8"
    if case.startswith("PYTHON"):  # in the C locale, where both variables change what Python does
        k, v = case.split("=")
        env["LANG"], env[k] = "C", v
    if case == "bytes":
        env = {k.encode(): v.encode() for k, v in env.items()}
        env[b"WINDED_TEST_BYTES"] = BAD_UTF8
        env[BAD_UTF8] = b"x"
        args.append(BAD_UTF8)
    server = Server(runtime, exits_with(3))
    try:
        stdin = open(tmp_path / "in.txt", "w+")
        outs = {}
        for kind, exe in launchers.items():
            with open(tmp_path / f"{kind}.out", "wb") as out:
                r = subprocess.run([str(exe), *args], env=env, stdin=stdin, stdout=out, stderr=subprocess.PIPE,
                                   cwd=tmp_path, timeout=DEADLINE_S, preexec_fn=lambda: os.umask(0o027))
            assert r.returncode == 3, (kind, r.stderr)
            outs[kind] = os.stat(tmp_path / f"{kind}.out")
        stdin.close()
    finally:
        server.close()
    py, nat = server.requests
    assert py["argv0"] == str(launchers["python"]) and nat["argv0"] == str(launchers["native"])
    for req, kind in ((py, "python"), (nat, "native")):
        assert req["umask"] == 0o027 and req["peer_uid"] == os.getuid()
        fds = req.pop("fds")
        assert len(fds) == 4
        ident = [(s.st_dev, s.st_ino) for s in fds]
        assert ident[0] == (os.stat(tmp_path / "in.txt").st_dev, os.stat(tmp_path / "in.txt").st_ino)
        assert ident[1] == (outs[kind].st_dev, outs[kind].st_ino)
        assert ident[3] == (os.stat(tmp_path).st_dev, os.stat(tmp_path).st_ino)
        del req["argv0"]
    assert nat == py
    assert nat["key"] == L.server_key() and nat["main_package"] is None
    if case == "no locale variables" or case == "LANG=C":
        assert nat["env"]["LC_CTYPE"] == "C.UTF-8"  # PEP 538, as in the interpreter
    if case == "LC_ALL=C":
        assert "LC_CTYPE" not in nat["env"]
    if case == "PYTHONCOERCECLOCALE=0":
        assert "LC_CTYPE" not in nat["env"]  # coercion off: the interpreter's rule, kept
    if case == "PYTHONUTF8=1":
        assert nat["args"][-1] == args[-1]  # UTF-8 mode in the C locale: the arguments decode as UTF-8
    if case == "bytes":
        assert os.fsencode(nat["env"]["WINDED_TEST_BYTES"]) == BAD_UTF8 and os.fsencode(nat["args"][-1]) == BAD_UTF8


def _caught(pid: int) -> int:
    """The signals a process catches (SigCgt of /proc/PID/status)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("SigCgt:"):
            return int(line.split()[1], 16)
    return 0


def _state(pid: int) -> str:
    return Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0]


@pytest.mark.parametrize("kind", ["python", "native"])
def test_signals_ctrl_z_and_death_by_signal(launchers, tmp_path, kind):
    """SIGTERM of the launcher reaches the child; the launcher then dies of the child's signal.
    Ctrl+Z (SIGTSTP) stops the child and the launcher; SIGCONT of the launcher resumes both.
    The child here is a real process of this test, whose pid the server's answer names."""
    runtime = tmp_path / "rt"
    runtime.mkdir(mode=0o700)
    child = subprocess.Popen(["sleep", "600"])

    def answer(conn, req):
        L.send_message(conn, "pid", str(child.pid))
        code = child.wait(DEADLINE_S)
        L.send_message(conn, "exit", f"{128 - code} {-code} 0.01")

    server = Server(runtime, answer)
    p = None
    try:
        p = subprocess.Popen([str(launchers[kind]), "live"], env=_env(runtime), stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE)
        need = (1 << (signal.SIGTERM - 1)) | (1 << (signal.SIGTSTP - 1))
        wait_for(lambda: _caught(p.pid) & need == need, "the launcher's handlers")
        p.send_signal(signal.SIGTSTP)
        wait_for(lambda: _state(p.pid) == "T" and _state(child.pid) == "T", "both stopped")
        p.send_signal(signal.SIGCONT)
        wait_for(lambda: _state(p.pid) != "T" and _state(child.pid) != "T", "both running again")
        p.send_signal(signal.SIGTERM)
        out, err = p.communicate(timeout=DEADLINE_S)
    finally:
        child.kill()
        child.wait()
        if p is not None and p.poll() is None:  # a launcher that did not reach the server
            p.kill()
            p.communicate()
        server.close()
    assert child.returncode == -signal.SIGTERM  # it got the launcher's SIGTERM
    assert p.returncode == -signal.SIGTERM and out == err == b"", err  # and the launcher died of it


@pytest.mark.parametrize("kind", ["python", "native"])
def test_exit_codes_sigkill_and_a_server_that_hangs_up(launchers, tmp_path, kind):
    runtime = tmp_path / "rt"
    runtime.mkdir(mode=0o700)
    env = _env(runtime)
    for answer, check in [
        (exits_with(7), lambda r: r.returncode == 7 and r.stderr == b""),
        (exits_with(137, signal.SIGKILL), lambda r: r.returncode == -signal.SIGKILL and r.stderr == b""),
        (lambda conn, req: L.send_message(conn, "pid", "4242"),
         lambda r: r.returncode == 1 and r.stderr == b"winded: error: the server ended before its child (pid 4242) reported\n"),
    ]:
        server = Server(runtime, answer)
        try:
            r = _run(launchers[kind], ["demo"], env)
        finally:
            server.close()
        assert check(r), (kind, r.returncode, r.stderr)
        assert len(server.requests) == 1


def test_refused_stale_or_missing_server_runs_the_python_entry(launchers, tmp_path):
    """Nothing ran in a server: the command runs in the launcher's own process, with the same
    output as the console script's (program name and all), and the server is asked once."""
    runtime = tmp_path / "rt"
    runtime.mkdir(mode=0o700)
    env = _env(runtime)
    args = ["animate", "x.bvh", "--no-such-option"]
    ref = _run(launchers["python"], args, dict(env, WINDED_SERVER="off"))
    assert ref.returncode == 2 and b"--no-such-option" in ref.stderr and b"Usage: winded animate" in ref.stderr
    for kind in ("python", "native"):
        server = Server(runtime, lambda conn, req: L.send_message(conn, "refused", "another winded version"))
        try:
            r = _run(launchers[kind], args, env)
        finally:
            server.close()
        assert (r.returncode, r.stdout, r.stderr) == (ref.returncode, ref.stdout, ref.stderr), kind
        assert len(server.requests) == 1, kind  # not asked again by the Python entry
        assert _run(launchers[kind], ["--version"], env).stdout == f"winded {L.server_key()['version']}\n".encode()  # no socket at all
        # a stale socket: a file nobody listens on
        s = socket.socket(socket.AF_UNIX)
        s.bind(server.path)
        s.close()
        try:
            r = _run(launchers[kind], args, env)
        finally:
            os.unlink(server.path)
        assert (r.returncode, r.stdout, r.stderr) == (ref.returncode, ref.stdout, ref.stderr), kind
        for mode in ("off", " OFF\t", "no", "False", "0"):
            server = Server(runtime, exits_with(5))
            try:
                r = _run(launchers[kind], ["--version"], dict(env, WINDED_SERVER=mode))
            finally:
                server.close()
            assert r.returncode == 0 and server.requests == [], (kind, mode)


def test_memcheck(tmp_path):
    """valgrind memcheck finds no error and no leak in the launcher: a request with every kind
    of string, an answer, the exit."""
    runtime = tmp_path / "rt"
    runtime.mkdir(mode=0o700)
    env = {k.encode(): v.encode() for k, v in _env(runtime).items()}
    env[b"WINDED_TEST_BYTES"] = BAD_UTF8
    server = Server(runtime, exits_with(4))
    try:
        r = subprocess.run(["valgrind", "--error-exitcode=99", "--leak-check=full", "--errors-for-leak-kinds=all",
                            "--show-leak-kinds=all", str(native_launcher()), "animate", BAD_UTF8, "x" * 5000],
                           env=env, capture_output=True, timeout=DEADLINE_S)
    finally:
        server.close()
    assert r.returncode == 4, r.stderr.decode()[-2000:]
    assert b"ERROR SUMMARY: 0 errors" in r.stderr and len(server.requests) == 1


def test_install_replaces_the_console_script_or_leaves_it(tmp_path):
    """install.sh's step, `python -m winded.native_launcher install BIN`: pip's console script at
    BIN becomes the native program, which runs; when the compiler fails, BIN stays the console
    script (one line, exit 1) and nothing is left beside it."""
    target = tmp_path / "bin" / "winded"
    target.parent.mkdir()
    target.write_text(CONSOLE_SCRIPT.format(python=sys.executable))
    target.chmod(0o755)
    env = _env(tmp_path / "no-runtime")
    cmd = [sys.executable, "-m", "winded.native_launcher", "install", str(target)]
    r = subprocess.run(cmd, env=dict(env, CC="false"), capture_output=True, text=True, timeout=DEADLINE_S)
    assert r.returncode == 1 and len(r.stderr.splitlines()) == 1 and "false failed" in r.stderr, r.stderr
    assert target.read_text().startswith("#!") and list(target.parent.iterdir()) == [target]
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=DEADLINE_S)
    assert r.returncode == 0, r.stderr
    assert target.read_bytes()[:4] == b"\x7fELF" and list(target.parent.iterdir()) == [target]
    v = _run(target, ["--version"], env)
    assert v.returncode == 0 and v.stdout == f"winded {L.server_key()['version']}\n".encode()
