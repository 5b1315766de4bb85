"""`winded server start|stop|status`: a resident warm process that runs winded's commands.

The server imports once what commands need (the CLI and typer's app, numpy, the BVH reader,
mechanics, physiology, expression, the writers), then waits on a Unix socket in a private
per-user directory (winded.launcher.runtime_dir).  For each call the launcher sends, it
checks the peer's user id (SO_PEERCRED), that the caller's winded version, checkout,
interpreter and interpreter environment (winded.launcher.startup_environment) are its own and
that none of winded's loaded source files changed since it started (else it refuses and the
launcher runs the command itself; after a source change the server also stops, so the next
WINDED_SERVER=auto call starts a fresh one), and forks.  The child takes the caller's stdin,
stdout, stderr and working directory (file descriptors received with SCM_RIGHTS), its
environment, umask and argv, rebuilds sys.stdin/stdout/stderr as the interpreter builds them
at start (line buffered on a terminal), and runs winded.cli.main; it then exits through the
interpreter's ordinary shutdown (atexit, flushing: the same exit codes as a new process).  The
server reaps it (os.wait4) and sends its exit status (and CPU time) to the launcher.  A
launcher that disappears without an answer (killed) gets its child killed.

This is the pattern of Gradle's daemon, dmypy, Emacs' server and Android's zygote; the
protocol is length-prefixed messages on a stream socket (winded.launcher; the native launcher,
runtime/launcher/, speaks it too), written here because no
maintained Python library forks warm workers with passed descriptors.  fork() needs a POSIX
system; the fork happens with no thread of the server's running Python code.
"""
from __future__ import annotations

import os
import sys
import time
from typing import Optional  # typer reads the annotations of the commands below

from winded import launcher as L


def _log(msg: str) -> None:
    sys.stderr.write(f"{time.strftime('%Y-%m-%d %H:%M:%S')} winded server[{os.getpid()}]: {msg}\n")
    sys.stderr.flush()


# what `winded animate` imports (found by listing sys.modules after a call); the rest of the
# commands import theirs in the child
_PRELOAD = ("numpy", "numpy.fft", "winded.cli.quick", "winded.cli.animate", "winded.cli.common", "winded.pipeline",
            "winded.motion.bvh", "winded.motion.load", "winded.motion.scene", "winded.motion.sense", "winded.humanoid",
            "winded.mechanics", "winded.breath", "winded.expression", "winded.expression.events",
            "winded.expression.filters", "winded.expression.rules", "winded.retarget", "winded.export",
            "winded.export.curves", "winded.export.keys", "winded.export.numfmt")


def _warm_up() -> None:
    """Import what commands need, once, before the first fork."""
    import importlib

    from winded.cli import get_app

    for name in _PRELOAD:
        importlib.import_module(name)
    get_app()
    _first_call()
    import gc

    gc.collect()
    gc.freeze()  # the children's collector leaves the server's objects alone: fewer pages copied


def _first_call() -> None:
    """One session of the built-in walk written as CSV and JSON, so that what a first call
    costs (numpy's first-use set-ups, regular expressions, ...) is paid here and not by each
    child, then frees a 16 MB block: glibc's malloc raises its mmap threshold to the size of the
    largest block freed (up to 32 MB), so a clip's text and arrays come from the heap instead of
    fresh zero-filled pages, as in a process that already ran a command.  A child forked after
    this costs 0.10-0.11 s of CPU on 006_10 (6,800 page faults), as a warm process does; after
    the imports only 0.13 s (11,400 faults).  Warnings are silenced and leave no trace
    (catch_warnings resets the once-registries)."""
    import contextlib
    import tempfile
    import warnings
    from pathlib import Path

    from winded.cli import spec
    from winded.cli.common import build_character, run_session
    from winded.motion.synth import clip
    from winded.pipeline import ClipSpec, HeartInputs, ReadOptions

    with tempfile.TemporaryDirectory(prefix="winded-server-") as d, warnings.catch_warnings(), \
            open(os.devnull, "w") as devnull, contextlib.redirect_stdout(devnull), contextlib.redirect_stderr(devnull):
        warnings.simplefilter("ignore")
        char = build_character(**{o.name: o.default for o in spec.CHARACTER})
        run_session([ClipSpec(motion=clip("walk", 9.0, fps=60.0), label="warm-up")], char, output=Path(d),
                    formats="csv,json", fps=None, head_path=None, heart=HeartInputs(), read=ReadOptions(),
                    method="segments", cutoff_hz=6.0, plot=None, quiet=True)
    block = bytearray(16 << 20)
    del block


def _source_stamps() -> dict[str, int]:
    """Modification times of winded's loaded modules (the server's code is their code)."""
    root = L.package_dir()
    stamps = {}
    for mod in list(sys.modules.values()):
        f = getattr(mod, "__file__", None)
        if f and f.startswith(root):
            try:
                stamps[f] = os.stat(f).st_mtime_ns
            except OSError:
                pass
    return stamps


def _sources_changed(stamps: dict[str, int]) -> bool:
    for f, t in stamps.items():
        try:
            if os.stat(f).st_mtime_ns != t:
                return True
        except OSError:
            return True
    return False


class _Server:
    def __init__(self, idle_timeout_s: float | None):
        self.idle_timeout_s = idle_timeout_s
        self.key = L.server_key()
        self.startup_env = L.startup_environment(os.environ)
        self.pid = os.getpid()
        self.started = time.time()
        self.served = 0
        self.children_cpu_s = 0.0
        self.children: dict[int, object] = {}  # pid -> the launcher's connection
        self.stopping = False
        self.last_request = time.monotonic()

    def status(self) -> dict:
        return {"pid": self.pid, **self.key, "socket": self.path, "started": self.started,
                "served": self.served, "running": len(self.children), "children_cpu_s": self.children_cpu_s,
                "idle_timeout_s": self.idle_timeout_s}

    def serve(self):
        """The server's loop; returns None when the server stops, the request in a child."""
        import fcntl
        import selectors
        import signal
        import socket

        directory = L.runtime_dir(create=True)
        if directory is None:
            raise SystemExit("winded server: the runtime directory is not private to this user")
        self.path = L.socket_path(directory, self.key)
        lock = open(self.path[:-5] + ".lock", "a")
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            _log("another server of this checkout runs; exiting")
            return None
        _warm_up()
        self.stamps = _source_stamps()
        try:
            os.unlink(self.path)  # a stale socket: its server is gone (we hold the lock)
        except FileNotFoundError:
            pass
        listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        listener.bind(self.path)
        os.chmod(self.path, 0o600)
        self.inode = os.stat(self.path).st_ino
        listener.listen(64)
        wake_r, wake_w = os.pipe()
        os.set_blocking(wake_r, False)
        os.set_blocking(wake_w, False)
        signal.set_wakeup_fd(wake_w)
        signal.signal(signal.SIGCHLD, lambda *a: None)
        signal.signal(signal.SIGHUP, signal.SIG_IGN)

        def on_term(signum, frame):
            self.stopping = True
        signal.signal(signal.SIGTERM, on_term)
        signal.signal(signal.SIGINT, on_term)
        sel = selectors.DefaultSelector()
        sel.register(listener, selectors.EVENT_READ, "accept")
        sel.register(wake_r, selectors.EVENT_READ, "wake")
        _log(f"listening on {self.path} (winded {self.key['version']} at {self.key['path']})")
        self.own = [listener, lock, wake_r, wake_w, sel]
        try:
            while True:
                self._reap(sel)
                if self.stopping and listener is not None:
                    sel.unregister(listener)
                    listener.close()
                    self.own.remove(listener)
                    listener = None
                    self._unlink()
                if self.stopping and not self.children:
                    return None
                timeout = None
                if self.idle_timeout_s and not self.children and not self.stopping:
                    timeout = max(0.0, self.last_request + self.idle_timeout_s - time.monotonic())
                    if timeout == 0.0:
                        _log("idle; stopping")
                        self.stopping = True
                        continue
                for k, _ in sel.select(timeout if timeout is not None else None):
                    if k.data == "wake":
                        try:
                            while os.read(wake_r, 512):
                                pass
                        except BlockingIOError:
                            pass
                    elif k.data == "accept" and listener is not None:
                        try:
                            conn, _ = listener.accept()
                        except OSError:
                            continue
                        req = self._handle(conn, sel)
                        if req is not None:  # this is the child
                            return req
                    elif isinstance(k.data, int):  # a launcher hung up before its child ended
                        pid = k.data
                        sel.unregister(k.fileobj)
                        try:
                            os.kill(pid, signal.SIGKILL)
                        except OSError:
                            pass
        finally:
            if os.getpid() == self.pid:
                self._unlink()
                _log("stopped")

    def _unlink(self) -> None:
        try:
            if os.stat(self.path).st_ino == self.inode:
                os.unlink(self.path)
        except (OSError, AttributeError):
            pass

    def _reap(self, sel) -> None:
        while self.children:
            try:
                pid, status, usage = os.wait4(-1, os.WNOHANG)
            except ChildProcessError:
                return
            if pid == 0:
                return
            conn = self.children.pop(pid, None)
            cpu_s = usage.ru_utime + usage.ru_stime
            self.children_cpu_s += cpu_s
            if conn is None:
                continue
            try:
                sel.unregister(conn)
            except (KeyError, ValueError):
                pass
            code = os.waitstatus_to_exitcode(status)
            try:
                conn.settimeout(5.0)
                L.send_message(conn, "exit", f"{code if code >= 0 else 128 - code} {max(0, -code)} {cpu_s!r}")
            except OSError:
                pass
            conn.close()

    def _handle(self, conn, sel):
        """One connection: answer a control request, or fork a child for a command (the
        child gets the request back; the server None)."""
        import selectors

        fds: list[int] = []
        try:
            conn.settimeout(10.0)
            if L.peer_uid(conn) != os.getuid():
                conn.close()
                return None
            kind, payload, fds = L.recv_message(conn, with_fds=True)
            msg = _literal(payload)
            if isinstance(msg, dict):
                msg["op"] = kind
            refusal = self._refusal(msg, fds)
            if refusal:
                L.send_message(conn, "refused", refusal)
                conn.close()
                for fd in fds:
                    os.close(fd)
                if refusal == "winded's sources changed since the server started":
                    _log(refusal + "; stopping")
                    self.stopping = True
                return None
            if msg["op"] == "status":
                L.send_message(conn, "status", repr(self.status()))
                conn.close()
                return None
            if msg["op"] == "stop":
                self.stopping = True
                L.send_message(conn, "stopping", str(self.pid))
                conn.close()
                return None
        except (OSError, KeyError, TypeError):
            conn.close()
            for fd in fds:
                os.close(fd)
            return None
        self.last_request = time.monotonic()
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:
            for c in self.children.values():
                c.close()
            for o in self.own:
                o.close() if hasattr(o, "close") else os.close(o)
            conn.close()
            return msg | {"fds": fds}
        for fd in fds:
            os.close(fd)
        self.served += 1
        self.children[pid] = conn
        try:
            L.send_message(conn, "pid", str(pid))
            conn.setblocking(False)
            sel.register(conn, selectors.EVENT_READ, pid)
        except OSError:  # the launcher is gone already
            os.kill(pid, 9)
        return None

    def _refusal(self, msg, fds) -> str | None:
        if not isinstance(msg, dict) or msg.get("op") not in ("run", "status", "stop"):
            return "not a request"
        if msg.get("key") != self.key:
            return "another winded version, checkout or interpreter"
        if msg["op"] != "run":
            return None
        if len(fds) != 4:
            return "stdin, stdout, stderr and the working directory expected"
        if not isinstance(msg.get("env"), dict) or L.startup_environment(msg["env"]) != self.startup_env:
            return "another interpreter environment (PYTHON*, locale or BLAS variables)"
        if _sources_changed(self.stamps):
            return "winded's sources changed since the server started"
        return None


def _literal(text: str):
    """A request's dict (a Python literal: ast.literal_eval evaluates nothing else), or None."""
    import ast

    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError, MemoryError, RecursionError):
        return None


def _become(req: dict) -> None:
    """In the child: take the caller's descriptors, directory, environment, umask and argv."""
    import io
    import signal

    signal.set_wakeup_fd(-1)
    for name in ("SIGCHLD", "SIGTERM", "SIGHUP"):
        signal.signal(getattr(signal, name), signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    fd_in, fd_out, fd_err, cwd = req["fds"]
    for fd, target in ((fd_in, 0), (fd_out, 1), (fd_err, 2)):
        os.dup2(fd, target)
        os.close(fd)
    os.fchdir(cwd)
    os.close(cwd)
    os.umask(int(req["umask"]))
    os.environ.clear()
    os.environ.update(req["env"])
    sys.argv = [req["argv0"], *req["args"]]
    sys.modules["__main__"].__package__ = req.get("main_package")  # click's program name

    def stream(fd, like, write):
        # as the interpreter makes its standard streams at start (Python/pylifecycle.c)
        buffered = not sys.__stdout__.write_through or not write  # write_through: python -u
        raw = io.open(fd, "wb" if write else "rb", buffering=-1 if buffered else 0, closefd=False)
        return io.TextIOWrapper(raw, encoding=like.encoding, errors=like.errors, newline="\n",
                                line_buffering=buffered and write and (fd == 2 or raw.isatty()),
                                write_through=not buffered)

    sys.stdin = sys.__stdin__ = stream(0, sys.__stdin__, False)
    sys.stdout = sys.__stdout__ = stream(1, sys.__stdout__, True)
    sys.stderr = sys.__stderr__ = stream(2, sys.__stderr__, True)


def serve_main(idle_timeout_s: float | None = None) -> None:
    """The server process (winded.launcher.spawn_server starts it); in a child, the command."""
    server = _Server(idle_timeout_s)
    req = server.serve()
    if req is None:
        return
    _become(req)
    _run_and_exit()


def _run_and_exit() -> None:
    """winded.cli.main, then what the interpreter does at exit that a caller can see (join the
    threads, atexit handlers, flush the standard streams, the exit status of SystemExit or of
    an uncaught exception), then os._exit: tearing down the server's ~150 MB of inherited
    objects would copy most of their pages (0.02-0.03 s of the child's CPU, for nothing)."""
    import threading

    code = 0
    try:
        from winded.cli import main

        main()
    except SystemExit as e:
        if e.code is None or isinstance(e.code, int):
            code = e.code or 0
        else:
            sys.stderr.write(f"{e.code}\n")
            code = 1
    except KeyboardInterrupt:
        sys.excepthook(*sys.exc_info())
        code = -2  # the interpreter ends by SIGINT then
    except BaseException:
        sys.excepthook(*sys.exc_info())
        code = 1
    threading._shutdown()  # the non-daemon threads, as at the interpreter's exit
    import atexit

    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            if stream is sys.stdout:
                code = 120  # the interpreter's status when flushing stdout fails at exit
    if code == -2:
        import signal

        signal.signal(signal.SIGINT, signal.SIG_DFL)
        os.kill(os.getpid(), signal.SIGINT)
    os._exit(code & 0xFF)


# ---- the command ---------------------------------------------------------------------------

READY_TIMEOUT_S = 300.0  # imports take ~1 s idle; minutes on a machine this loaded are possible


def start(idle_timeout_s: float | None = None) -> int:
    from winded.cli import error_exit

    st = L.request("status")
    if st and "status" in st:
        sys.stdout.write(f"winded server: already running (pid {st['status']['pid']}, {st['status']['socket']})\n")
        return 0
    directory = L.runtime_dir(create=True)
    if directory is None:
        error_exit("the runtime directory ($XDG_RUNTIME_DIR/winded or /tmp/winded-UID) is not private "
                   "to this user (mode 0700, owned by you)", code=1)
    path = L.socket_path(directory, L.server_key())
    if len(path.encode()) >= L.SUN_PATH_MAX:
        error_exit(f"{path}: too long for a Unix socket ({L.SUN_PATH_MAX} bytes); set XDG_RUNTIME_DIR to a shorter path", code=1)
    log = path[:-5] + ".log"
    proc = L.spawn_server(idle_timeout_s, log)
    deadline = time.monotonic() + READY_TIMEOUT_S
    while time.monotonic() < deadline:
        st = L.request("status")
        if st and "status" in st:
            sys.stdout.write(f"winded server: started (pid {st['status']['pid']}, {path})\n")
            return 0
        if proc.poll() is not None:
            st = L.request("status")  # another start won the race
            if st and "status" in st:
                sys.stdout.write(f"winded server: already running (pid {st['status']['pid']}, {path})\n")
                return 0
            error_exit(f"the server exited ({proc.returncode}) before it listened; see {log}", code=1)
        time.sleep(0.05)
    error_exit(f"the server did not listen within {READY_TIMEOUT_S:.0f} s; see {log}", code=1)
    return 1


def stop() -> int:
    reply = L.request("stop")
    if not reply or "stopping" not in reply:
        sys.stdout.write("winded server: not running\n")
        return 0
    pid = int(reply["stopping"])
    deadline = time.monotonic() + READY_TIMEOUT_S
    while time.monotonic() < deadline:  # running commands finish first
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.05)
    sys.stdout.write(f"winded server: stopped (pid {pid})\n")
    return 0


def status() -> int:
    reply = L.request("status")
    if not reply or "status" not in reply:
        sys.stdout.write("winded server: not running\n")
        return 3  # as `systemctl status` says of a unit that is not running
    s = reply["status"]
    up_s = time.time() - s["started"]
    idle = f", stops after {s['idle_timeout_s']:g} s idle" if s.get("idle_timeout_s") else ""
    sys.stdout.write(f"winded server: running (pid {s['pid']}, up {up_s:.0f} s{idle})\n"
                     f"  socket: {s['socket']}\n  winded {s['version']} at {s['path']}\n  python: {s['python']}\n"
                     f"  commands served: {s['served']}, running now: {s['running']}\n")
    return 0


def register(app) -> None:
    import typer

    group = typer.Typer(help="A resident warm process that runs winded's commands (docs/server.md).",
                        no_args_is_help=True)

    @group.command("start")
    def start_cmd(idle_timeout: Optional[float] = typer.Option(
            None, "--idle-timeout", help="Stop after this many seconds without a command (default: never).")):
        """Start the server of this checkout (in the background)."""
        raise typer.Exit(start(idle_timeout))

    @group.command("stop")
    def stop_cmd():
        """Stop the server (commands it runs finish first)."""
        raise typer.Exit(stop())

    @group.command("status")
    def status_cmd():
        """Say whether the server runs (exit 0) or not (exit 3)."""
        raise typer.Exit(status())

    app.add_typer(group, name="server")
