"""The `winded` command's entry point: a launcher that imports no numpy.

Python's start and numpy's import alone cost 2.3-2.7x the work of `winded animate` on a
9-second clip (bench/cli_startup.py), so a command can be fast from its first millisecond only
in a process that is already warm.  When a resident server of this checkout is running
(`winded server start`; winded.cli.server), this launcher hands it the call over a Unix socket:
argv, the environment and the client's stdin, stdout, stderr and working directory as file
descriptors (SCM_RIGHTS), so isatty, pipes and redirections behave as in this process.  The
server forks a child from its warm state, the child runs winded.cli.main, and its exit status
comes back here; this process exits with it (or dies of the same signal).  Ctrl+C, SIGTERM,
SIGHUP, SIGQUIT and Ctrl+Z (SIGTSTP) of this process are passed on to the child.

Without a server, with WINDED_SERVER=off, for `winded server ...`, or whenever anything is not
as expected (no socket, a stale socket, a server of another version, checkout, interpreter or
interpreter environment, a directory not private to this user, a peer of another user), the
command runs in this process, as it always did, silently.  WINDED_SERVER=auto also starts a
server in the background when none answers (this call still runs here); it stops after
AUTO_IDLE_S without requests.

Written with the standard library only (_socket, array, struct): a client library for a
protocol of two messages would cost more to import than the protocol does.

Where install.sh found a C compiler, `winded` is the native launcher instead
(runtime/launcher/winded_launcher.c, built by winded.native_launcher with this module's
constants): the same protocol without an interpreter's start; when no server takes a call it
execs this interpreter, which runs main(server_tried=True).
"""
from __future__ import annotations

import os
import sys

# a server left without requests this long stops (WINDED_SERVER=auto); a daemon that outlives
# its use holds memory (~150 MB resident here) for nothing.  Gradle's daemon idles out after 3 h.
AUTO_IDLE_S = 1800.0
MAX_MESSAGE_BYTES = 16 << 20
TIMEOUT_S = 30.0  # a connection's send and receive of the handshake; the child's exit has none
FORWARDED = ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT")
OFF_MODES = ("off", "0", "no", "false")  # WINDED_SERVER values that never use a server
RUNTIME_SUBDIR = "winded"  # under $XDG_RUNTIME_DIR
TMP_RUNTIME_PREFIX = "/tmp/winded-"  # + the user id, without XDG_RUNTIME_DIR
SUN_PATH_MAX = 108  # sun_path's size on Linux: a longer socket path cannot be connected to
# (the native launcher, runtime/launcher/winded_launcher.c, is built with these constants and
# the server's key written into its header by winded.native_launcher: one source of truth)


def package_dir() -> str:
    return os.path.dirname(os.path.dirname(os.path.realpath(__file__)))


def server_key() -> dict:
    """What a server must share with a client to be used: winded's version and checkout, and
    the interpreter."""
    from winded import __version__

    return {"version": __version__, "path": package_dir(), "python": os.path.realpath(sys.executable),
            "python_version": sys.version}


def startup_environment(env) -> dict:
    """The variables read once when an interpreter (and numpy) start: a server whose own
    differ would not behave as a new process of the client (locale and stream encodings,
    module search path, warning filters, hash seed, BLAS threads, ...)."""
    return {k: v for k, v in env.items()
            if k.startswith(("PYTHON", "LC_", "OPENBLAS", "OMP_", "MKL_", "NUMPY_")) or k == "LANG"}


def runtime_dir(create: bool = False) -> str | None:
    """The per-user directory of the socket ($XDG_RUNTIME_DIR/winded or /tmp/winded-UID),
    mode 0700 and owned by this user; None when it is missing (and not created) or not private."""
    import stat

    base = os.environ.get("XDG_RUNTIME_DIR")
    path = os.path.join(base, RUNTIME_SUBDIR) if base and os.path.isabs(base) else f"{TMP_RUNTIME_PREFIX}{os.getuid()}"
    if create:
        try:
            os.mkdir(path, 0o700)
        except FileExistsError:
            pass
    try:
        st = os.lstat(path)
    except OSError:
        return None
    if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid() or st.st_mode & 0o077:
        return None
    return path


def socket_path(directory: str, key: dict) -> str:
    """One socket per checkout and interpreter (several checkouts may each run a server)."""
    import zlib

    tag = zlib.crc32("\0".join(key.values()).encode()) & 0xFFFFFFFF
    return os.path.join(directory, f"server-{tag:08x}.sock")


# The protocol: length-prefixed messages "KIND PAYLOAD" on a stream socket.  A caller's request
# is "run {...}" (or "status {...}", "stop {...}") with a Python literal of a dict (repr; the
# server reads it with ast.literal_eval, which evaluates literals only); the answers are
# "pid N", "exit CODE SIGNAL CPU_S", "refused REASON", "status {...}", "stopping PID".  Not
# JSON: json imports re, and socket.py imports enum and selectors, 5-15 ms of a launcher's
# start on an interpreter whose site has not imported them; _socket is the C module itself.


def send_message(sock, kind: str, payload="", fds=()) -> None:
    data = f"{kind} {payload}".encode("utf-8")
    data = len(data).to_bytes(4, "big") + data
    if fds:
        import _socket
        from array import array

        sent = sock.sendmsg([data], [(_socket.SOL_SOCKET, _socket.SCM_RIGHTS, array("i", fds))])
        data = data[sent:]
    if data:
        sock.sendall(data)


def recv_message(sock, with_fds: bool = False):
    """One message: (kind, payload, descriptors sent with its first bytes); kind None at EOF
    or on a malformed message.  Reads no byte past the message (the next one, e.g. a child's
    exit after its pid, may already be there)."""
    fds: list[int] = []
    if with_fds:
        import _socket
        from array import array

        chunk, ancillary, _, _ = sock.recvmsg(4, _socket.CMSG_SPACE(8 * array("i").itemsize))
        for level, typ, data in ancillary:
            if level == _socket.SOL_SOCKET and typ == _socket.SCM_RIGHTS:
                a = array("i")
                a.frombytes(data[:len(data) - len(data) % a.itemsize])
                fds += list(a)
    else:
        chunk = sock.recv(4)
    buf = bytearray(chunk)
    try:
        if not buf:
            raise EOFError
        while len(buf) < 4:
            more = sock.recv(4 - len(buf))
            if not more:
                raise EOFError
            buf += more
        n = int.from_bytes(buf[:4], "big")
        if n > MAX_MESSAGE_BYTES:
            raise EOFError
        while len(buf) < 4 + n:
            more = sock.recv(min(1 << 20, 4 + n - len(buf)))
            if not more:
                raise EOFError
            buf += more
        kind, _, payload = bytes(buf[4:4 + n]).decode("utf-8").partition(" ")
        return kind, payload, fds
    except (EOFError, UnicodeDecodeError):
        for fd in fds:
            os.close(fd)
        return None, "", []


def peer_uid(sock) -> int:
    import _socket
    import struct

    creds = sock.getsockopt(_socket.SOL_SOCKET, _socket.SO_PEERCRED, struct.calcsize("3i"))
    return struct.unpack("3i", creds)[1]


def connect(timeout_s: float | None = TIMEOUT_S):
    """A socket connected to this checkout's server, or None (no server, a stale socket, not
    private, another user's)."""
    import _socket

    directory = runtime_dir()
    if directory is None:
        return None
    path = socket_path(directory, server_key())
    if len(path.encode()) >= SUN_PATH_MAX:
        return None
    s = _socket.socket(_socket.AF_UNIX, _socket.SOCK_STREAM)
    s.settimeout(timeout_s)
    try:
        s.connect(path)
        if peer_uid(s) != os.getuid():
            raise OSError("the server belongs to another user")
    except OSError:
        s.close()
        return None
    return s


def request(op: str, timeout_s: float = TIMEOUT_S):
    """Send a control request (status, stop) to this checkout's server: its answer as
    {kind: value} ({"status": {...}}, {"stopping": pid}, {"refused": reason}), or None."""
    s = connect(timeout_s)
    if s is None:
        return None
    try:
        send_message(s, op, repr({"key": server_key()}))
        kind, payload, _ = recv_message(s)
    except OSError:
        return None
    finally:
        s.close()
    if kind == "status":
        import ast

        return {"status": ast.literal_eval(payload)}
    if kind == "stopping":
        return {"stopping": int(payload)}
    if kind == "refused":
        return {"refused": payload}
    return None


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def forward(args: list[str]):
    """Run `winded ARGS` in the server: its exit status (an int, or ("signal", n) when the child
    died of signal n), or None when no server took the call (nothing ran)."""
    import signal

    s = connect()
    if s is None:
        return None
    try:
        cwd = os.open(".", os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    except OSError:
        s.close()
        return None
    try:
        # __main__'s package: click names the program after it ("python -m winded" or "winded")
        main_package = getattr(sys.modules.get("__main__"), "__package__", None)
        send_message(s, "run", repr({"key": server_key(), "argv0": sys.argv[0], "args": list(args),
                                     "main_package": main_package, "env": dict(os.environ), "umask": _umask()}),
                     fds=(0, 1, 2, cwd))
        kind, payload, _ = recv_message(s)
    except (OSError, ValueError):  # a closed stdin/stdout (EBADF), a dead server: run here
        s.close()
        return None
    finally:
        os.close(cwd)
    if kind != "pid":
        s.close()
        return None  # refused (another version, changed sources, ...): nothing ran
    child = int(payload)

    def pass_on(signum, frame):
        try:
            os.kill(child, signum)
        except OSError:
            pass

    def stop(signum, frame):  # Ctrl+Z: the child stops, then this process, as one job
        try:
            os.kill(child, signal.SIGSTOP)
        except OSError:
            pass
        os.kill(os.getpid(), signal.SIGSTOP)
        try:
            os.kill(child, signal.SIGCONT)
        except OSError:
            pass

    for name in FORWARDED:
        signal.signal(getattr(signal, name), pass_on)
    signal.signal(signal.SIGTSTP, stop)
    s.settimeout(None)
    try:
        kind, payload, _ = recv_message(s)
    except OSError:
        kind = None
    s.close()
    if kind != "exit":
        sys.stderr.write(f"winded: error: the server ended before its child (pid {child}) reported\n")
        return 1
    code, signum, _cpu_s = payload.split()
    if int(signum):
        return ("signal", int(signum))
    return int(code)


def spawn_server(idle_timeout_s: float | None, log_path: str | None = None):
    """Start a server of this checkout and interpreter in the background (a new session, no
    terminal): the process (subprocess.Popen), not yet listening."""
    import subprocess

    code = (f"import sys; sys.path.insert(0, {os.path.dirname(package_dir())!r})\n"
            f"from winded.cli.server import serve_main; serve_main({idle_timeout_s!r})\n")
    log = open(log_path, "ab") if log_path else subprocess.DEVNULL
    try:
        return subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.DEVNULL, stdout=log, stderr=log,
                                start_new_session=True, close_fds=True)
    finally:
        if log_path:
            log.close()


def _exit_with(status) -> None:
    if isinstance(status, tuple):  # the child died of a signal: so does this process
        import signal

        signum = status[1]
        sys.stdout.flush()
        try:
            signal.signal(signum, signal.SIG_DFL)
        except (OSError, ValueError):  # SIGKILL, SIGSTOP: always their default
            pass
        os.kill(os.getpid(), signum)
        raise SystemExit(128 + signum)
    raise SystemExit(status)


def main(server_tried: bool = False) -> None:
    """The `winded` command.  server_tried: the native launcher (runtime/launcher/) already
    tried the server and none took the call, so go on as when forward() returns None."""
    args = sys.argv[1:]
    mode = os.environ.get("WINDED_SERVER", "").strip().lower()
    if mode not in OFF_MODES and args[:1] != ["server"]:
        status = None if server_tried else forward(args)
        if status is not None:
            _exit_with(status)
        if mode == "auto":
            directory = runtime_dir(create=True)
            if directory is not None:
                try:
                    spawn_server(AUTO_IDLE_S, socket_path(directory, server_key())[:-5] + ".log")
                except OSError:
                    pass
    from winded.cli import main as cli_main

    cli_main()
