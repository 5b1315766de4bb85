"""The preview's local HTTP server (standard library `http.server`, one thread per request).

Routes (docs/preview.md has the details):

    GET  /                      the page (static files from the package's ``static`` folder only)
    GET  /api/session           the current result: curves, ARKit weights, body, summary (JSON)
    GET  /api/body              the skeleton and its joint positions for the body view (JSON)
    GET  /api/head.glb          the head with its morph targets
    GET  /api/poses             the session as a pose stream + the character's runtime options,
                                for the page's own runtime (WebAssembly; model.PreviewModel.poses)
    POST /api/character         recompute for new character values (JSON object of flat keys)
    GET  /api/character.toml    the current character as a file `winded animate --character` reads
    GET  /api/character.json    the same, JSON
    GET  /api/export?format=F   the current result as F in csv, json, glb, livelink, blender
    GET  /api/status            generation counters and the last recompute's timings; `live`:
                                the live feed address given to `winded preview --live` (or null)

Every request is validated: unknown fields, wrong types, out-of-range values and malformed JSON
get a 4xx with a one-line message (``{"error": ...}``); an unexpected failure is a 500 with its
message and the server carries on.  Requests must name this server in ``Host`` (and, for a
POST, in ``Origin`` when a browser sends one), which keeps other web sites and DNS-rebinding
pages from driving it; POST bodies must be ``application/json`` and at most 64 KiB.

Recomputations go through `winded.preview.recompute.Recomputer`: one runs, at most one waits,
and a newer request supersedes the waiting one and stops the running one at its next progress
report.  A superseded request is answered ``{"status": "superseded", ...}`` (HTTP 200: the
request was valid; a newer one simply won).
"""
from __future__ import annotations

import json
import mimetypes
import sys
import threading
import traceback
from dataclasses import replace
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import parse_qs, unquote, urlsplit

from winded.character import SEED_MAX, Character, check_flat_types, normalize_keys
from winded.errors import WindedError
from winded.textfile import parse_json
from winded.preview.model import EXPORT_FORMATS, PreviewModel, Result
from winded.preview.recompute import Recomputer

STATIC_DIR = Path(__file__).resolve().parent / "static"
MAX_BODY_BYTES = 64 * 1024
LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")

# Ranges for the page's controls (the validation ranges are those of winded.character & co;
# the sliders span the useful part and the number boxes take the whole range).
FIELDS = {
    "age": {"min": 10, "max": 100, "step": 1, "unit": "years"},
    "height": {"min": 1.0, "max": 2.5, "step": 0.01, "unit": "m"},
    "mass": {"min": 20, "max": 300, "step": 0.5, "slider_max": 160, "slider_min": 35, "unit": "kg"},
    "training_level": {"min": 0, "max": 10, "step": 0.5, "unit": "Firstbeat class"},
    "expressiveness": {"min": 0, "max": 5, "step": 0.05, "slider_max": 2, "unit": "x"},
    "load_left": {"min": 0, "max": 200, "step": 0.5, "slider_max": 40, "unit": "kg"},
    "load_right": {"min": 0, "max": 200, "step": 0.5, "slider_max": 40, "unit": "kg"},
    "load_back": {"min": 0, "max": 200, "step": 0.5, "slider_max": 60, "unit": "kg"},
    "seed": {"min": 0, "max": SEED_MAX, "step": 1},
    "sex": {"choices": ["unspecified", "female", "male"]},
    "heart_model": {"choices": ["improved", "paper"]},
}


class RequestError(Exception):
    """A bad request: answered with `status` and the message, never a crash."""

    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = status


def parse_character_request(body: bytes, current: Character) -> Character:
    """Validate a POST /api/character body against the current character; raise RequestError."""
    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError:
        raise RequestError(400, "request body is not UTF-8 text; expected a JSON object of character fields") from None
    try:
        values = parse_json(text, where="request body", what="a JSON object of character fields")
    except WindedError as e:
        raise RequestError(400, str(e)) from None
    if not isinstance(values, dict):
        raise RequestError(400, f"expected a JSON object of character fields, got {type(values).__name__}")
    try:
        values = normalize_keys(values, "character")
        check_flat_types(values, "character")
    except WindedError as e:
        raise RequestError(400, str(e)) from None
    if "engine" in values and values["engine"] != current.engine:
        raise RequestError(400, f"engine is set on the command line (now {current.engine!r}); "
                                "restart the preview with --engine to change it")
    base = current
    # null means "the skeleton's height" for height (Character.from_flat reads null as "keep")
    if "height" in values and values["height"] is None:
        base = replace(current, height_given=False)
    for k in ("hr_rest", "hr_max", "vo2max"):
        if k in values and values[k] is None:
            base = replace(base, person=replace(base.person, **{_PERSON_FIELD[k]: None}))
    try:
        return Character.from_flat(values, base=base, source="character")
    except WindedError as e:
        raise RequestError(400, str(e)) from None


_PERSON_FIELD = {"hr_rest": "hr_rest_bpm", "hr_max": "hr_max_bpm", "vo2max": "vo2max_ml_kg_min"}


def resolve_static(url_path: str, root: Path = STATIC_DIR) -> Path:
    """The file under `root` that `url_path` names; RequestError 404/400 for anything else
    (parent segments, encoded or not, backslashes, NUL, symlinks out of the folder)."""
    path = unquote(url_path)
    if "\0" in path or "\\" in path:
        raise RequestError(400, "bad characters in path")
    parts = [p for p in path.split("/") if p not in ("", ".")]
    if any(p == ".." for p in parts):
        raise RequestError(404, "not found")
    if not parts:
        parts = ["index.html"]
    root = root.resolve()
    target = root.joinpath(*parts).resolve()
    if not target.is_relative_to(root) or not target.is_file():
        raise RequestError(404, "not found")
    return target


class PreviewServer:
    """The preview's state (model, current result, recomputer) and its HTTP server.

    model : PreviewModel;  character : the starting character;  host, port : where to listen
    (port 0 = any free port).  The first result is computed before the server answers.
    """

    def __init__(self, model: PreviewModel, character: Character, *, host: str = "127.0.0.1",
                 port: int = 8765, static_dir: Path = STATIC_DIR, log=None, live_url: str | None = None):
        self.model = model
        # the `winded live --out ws://...` feed the page connects to (None: no live mode); the
        # page connects only to this address (or the one its user types or gives as ?live=)
        self.live_url = live_url
        self.static_dir = Path(static_dir)
        if not (self.static_dir / "index.html").is_file():
            raise WindedError(f"{self.static_dir}: the page is not built; run `npm --prefix web ci && "
                              "npm --prefix web run build` (install.sh does it)")
        self.log = log or (lambda msg: sys.stderr.write(msg + "\n"))
        self._lock = threading.Lock()
        self.current: Result = model.compute(character, generation=0)
        self.recomputer = Recomputer(self._compute)
        self.httpd = ThreadingHTTPServer((host, port), _make_handler(self))
        self.httpd.daemon_threads = True
        self.host = host
        self.port = int(self.httpd.server_address[1])
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    @property
    def loopback(self) -> bool:
        return self.host in LOOPBACK_HOSTS or self.host.startswith("127.")

    def _compute(self, character, check, generation):
        return self.model.compute(character, check, generation=generation)

    def recompute(self, character: Character):
        """Recompute for `character` (blocking); returns the recomputer's Outcome.  The result
        becomes current unless a newer one already has."""
        outcome = self.recomputer.submit(character)
        if outcome.status == "done":
            with self._lock:
                if outcome.result.generation > self.current.generation:
                    self.current = outcome.result
        return outcome

    def start(self) -> "PreviewServer":
        """Serve in a background thread (for tests and tools)."""
        self._thread = threading.Thread(target=self.httpd.serve_forever, name="winded-preview-http", daemon=True)
        self._thread.start()
        return self

    def serve_forever(self) -> None:
        self.httpd.serve_forever()

    def close(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()
        self.recomputer.close()


def _make_handler(app: PreviewServer):
    class Handler(BaseHTTPRequestHandler):
        server_version = "winded-preview"
        protocol_version = "HTTP/1.1"
        timeout = 30  # s per socket read: a stalled client cannot hold a thread for ever

        def log_message(self, fmt, *args):  # quiet: errors are logged where they happen
            pass

        # ---------------------------------------------------------- plumbing
        def _send(self, status: int, body: bytes, ctype: str, *, headers: dict | None = None, head_only=False):
            self.send_response(status)
            self.send_header("Content-Type", ctype)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("X-Content-Type-Options", "nosniff")
            self.send_header("Cache-Control", "no-store")
            for k, v in (headers or {}).items():
                self.send_header(k, v)
            self.end_headers()
            if not head_only:
                self.wfile.write(body)

        def _json(self, status: int, doc, **kw):
            self._send(status, json.dumps(doc, separators=(",", ":")).encode("utf-8"), "application/json", **kw)

        def _error(self, status: int, message: str):
            # a refused request's body may be unread: close rather than parse it as the next request
            self.close_connection = True
            self._json(status, {"error": message, "status": status}, headers={"Connection": "close"})

        def _check_host(self):
            if not app.loopback:
                return
            host = (self.headers.get("Host") or "").strip()
            name = host.rsplit(":", 1)[0] if not host.startswith("[") else host[1:host.find("]")]
            if name not in LOOPBACK_HOSTS:
                raise RequestError(403, f"Host {host!r} not allowed; open the preview at {app.url}")

        def _check_origin(self):
            # a browser names the page that sends a POST; it must be this server's own page
            origin = self.headers.get("Origin")
            if origin is None:
                return  # not a browser (curl, scripts)
            parts = urlsplit(origin)
            host = (self.headers.get("Host") or "").strip().lower()
            if parts.scheme != "http" or parts.netloc.lower() != host:
                raise RequestError(403, f"Origin {origin!r} not allowed; POST from the preview page itself")

        def _dispatch(self, method: str):
            try:
                self._check_host()
                url = urlsplit(self.path)
                route = getattr(self, f"_{method}_{_ROUTES.get(url.path, 'static')}", None)
                if route is None:
                    raise RequestError(405, f"{method} not allowed on {url.path}")
                route(url)
            except RequestError as e:
                try:
                    self._error(e.status, str(e))
                except OSError:  # the client is gone: nobody to answer
                    pass
            except (BrokenPipeError, ConnectionResetError):
                pass
            except Exception as e:  # never let one request take the server down
                app.log(f"winded preview: error on {method} {self.path}:\n{traceback.format_exc()}")
                try:
                    self._error(500, f"internal error: {type(e).__name__}: {e}")
                except OSError:
                    pass

        def do_GET(self):
            self._dispatch("GET")

        def do_HEAD(self):
            self._dispatch("HEAD")

        def do_POST(self):
            self._dispatch("POST")

        def do_PUT(self):
            self._dispatch("PUT")

        def do_DELETE(self):
            self._dispatch("DELETE")

        # ---------------------------------------------------------- routes
        def _no_query(self, url):
            if url.query:
                raise RequestError(400, f"{url.path} takes no query parameters")

        def _GET_static(self, url, head_only=False):
            path = resolve_static(url.path, app.static_dir)
            ctype = mimetypes.guess_type(path.name)[0] or "application/octet-stream"
            if path.suffix in (".js", ".mjs"):
                ctype = "text/javascript"
            if ctype.startswith("text/") and "charset" not in ctype:
                ctype += "; charset=utf-8"
            self._send(200, path.read_bytes(), ctype, head_only=head_only)

        def _HEAD_static(self, url):
            self._GET_static(url, head_only=True)

        def _GET_session(self, url):
            self._no_query(url)
            with app._lock:
                body = app.current.payload
            self._send(200, body, "application/json")

        def _GET_body(self, url):
            self._no_query(url)
            with app._lock:
                session = app.current.session
            self._send(200, app.model.body_payload(session), "application/json")

        def _GET_poses(self, url):
            self._no_query(url)
            with app._lock:
                cur = app.current
            self._send(200, app.model.poses(cur.session, cur.character), "application/json")

        def _GET_head(self, url):
            self._no_query(url)
            self._send(200, app.model.head_glb(), "model/gltf-binary")

        def _GET_status(self, url):
            self._no_query(url)
            r = app.recomputer
            with app._lock:
                cur = app.current
            self._json(200, {"generation": cur.generation, "requested": r.generation, "completed": r.completed,
                             "superseded": r.superseded, "compute_s": cur.compute_s, "encode_s": cur.encode_s,
                             "payload_bytes": len(cur.payload), "fields": FIELDS,
                             "export_formats": list(EXPORT_FORMATS), "live": app.live_url})

        def _GET_export(self, url):
            q = parse_qs(url.query, keep_blank_values=True)
            unknown = sorted(set(q) - {"format"})
            if unknown:
                raise RequestError(400, f"unknown query parameter(s) {', '.join(unknown)}; expected format")
            fmts = q.get("format", [])
            if len(fmts) != 1 or fmts[0] not in EXPORT_FORMATS:
                got = fmts[0] if len(fmts) == 1 else fmts
                raise RequestError(400, f"format must be one of {', '.join(EXPORT_FORMATS)}, got {got!r}")
            with app._lock:
                session = app.current.session
            data, name, ctype = app.model.export(session, fmts[0])
            self._send(200, data, ctype, headers={"Content-Disposition": f'attachment; filename="{name}"'})

        def _character_file(self, url, fmt):
            self._no_query(url)
            with app._lock:
                character = app.current.character
            data, name, ctype = PreviewModel.character_file(character, fmt)
            self._send(200, data, ctype, headers={"Content-Disposition": f'attachment; filename="{name}"'})

        def _GET_character_toml(self, url):
            self._character_file(url, "toml")

        def _GET_character_json(self, url):
            self._character_file(url, "json")

        def _POST_character(self, url):
            self._no_query(url)
            self._check_origin()
            ctype = (self.headers.get("Content-Type") or "").split(";")[0].strip().lower()
            if ctype != "application/json":
                raise RequestError(415, f"Content-Type must be application/json, got {ctype or 'none'!r}")
            lengths = self.headers.get_all("Content-Length") or []
            if len(set(lengths)) > 1:
                raise RequestError(400, f"{len(lengths)} different Content-Length headers; expected one")
            length = lengths[0].strip() if lengths else None
            if length is None:
                raise RequestError(411, "Content-Length required")
            # digits only (RFC 9110 8.6): int() would also take '5_0', ' +50', '٥٠'
            if not (length.isascii() and length.isdigit() and len(length) <= 12):
                raise RequestError(400, f"bad Content-Length {length[:40]!r}; expected a number of bytes")
            n = int(length)
            if n > MAX_BODY_BYTES:
                raise RequestError(413, f"request body of {n} bytes; at most {MAX_BODY_BYTES} allowed")
            try:
                body = self.rfile.read(n)
            except TimeoutError:  # the client sent fewer bytes than announced and waits
                raise RequestError(408, f"request body: got less than the {n} bytes of Content-Length "
                                        f"within {self.timeout} s") from None
            if len(body) < n:  # the client closed its side early
                raise RequestError(400, f"request body of {len(body)} bytes; Content-Length announced {n}")
            with app._lock:
                current = app.current.character
            character = parse_character_request(body, current)
            outcome = app.recompute(character)
            if outcome.status == "done":
                self._send(200, outcome.result.payload, "application/json")
            elif outcome.status == "superseded":
                self._json(200, {"status": "superseded", "generation": outcome.generation,
                                 "latest": app.recomputer.generation})
            elif isinstance(outcome.error, WindedError):
                raise RequestError(400, str(outcome.error))
            else:
                err = outcome.error
                app.log(f"winded preview: recomputation failed: {''.join(traceback.format_exception(err))}")
                raise RequestError(500, f"recomputation failed: {type(err).__name__}: {err}")

    return Handler


_ROUTES = {
    "/api/session": "session",
    "/api/body": "body",
    "/api/poses": "poses",
    "/api/head.glb": "head",
    "/api/status": "status",
    "/api/export": "export",
    "/api/character": "character",
    "/api/character.toml": "character_toml",
    "/api/character.json": "character_json",
}
