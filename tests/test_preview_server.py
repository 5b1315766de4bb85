"""The preview server over real sockets: its API on a real session (shared CMU clips through the
real pipeline), every kind of bad request (4xx with a message, server still answering), path
traversal, superseded recomputations, exports that winded's readers accept, and the command."""
from __future__ import annotations

import http.client
import json
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from conftest import MOCAP

WALK = MOCAP / "cmu_iclone" / "007_04.bvh"
RUN = MOCAP / "cmu_iclone" / "002_03.bvh"


@pytest.fixture(scope="module")
def server():
    from winded.character import Character
    from winded.pipeline import ClipSpec
    from winded.preview.model import PreviewModel
    from winded.preview.server import PreviewServer

    specs = [ClipSpec(path=WALK, loop=2), ClipSpec(path=RUN, loop=30, rest_after_s=4.0)]
    model = PreviewModel(specs)  # procedural head
    srv = PreviewServer(model, Character.from_flat({"training_level": 5}), port=0, log=lambda m: None).start()
    yield srv
    srv.close()


def request(srv, method, path, body=None, headers=None):
    conn = http.client.HTTPConnection("127.0.0.1", srv.port, timeout=60)
    h = {"Host": f"127.0.0.1:{srv.port}"}
    h.update(headers or {})
    if body is not None and not isinstance(body, bytes):
        body = json.dumps(body).encode()
        h.setdefault("Content-Type", "application/json")
    conn.putrequest(method, path, skip_host=True, skip_accept_encoding=True)
    for k, v in h.items():
        conn.putheader(k, v)
    if body is not None and "Content-Length" not in h:
        conn.putheader("Content-Length", str(len(body)))
    conn.endheaders(body)
    resp = conn.getresponse()
    data = resp.read()
    conn.close()
    return resp.status, dict(resp.getheaders()), data


def post_character(srv, values, **kw):
    return request(srv, "POST", "/api/character", values, **kw)


def alive(srv):
    status, _, data = request(srv, "GET", "/api/status")
    assert status == 200
    return json.loads(data)


def series(doc, key):
    from winded.preview.model import decode_b64_array
    return next(decode_b64_array(s["data"]) for s in doc["series"] if s["key"] == key)


def test_session_payload(server):
    from winded.preview.model import decode_b64_array

    status, headers, data = request(server, "GET", "/api/session")
    assert status == 200 and headers["Content-Type"] == "application/json"
    doc = json.loads(data)
    t = decode_b64_array(doc["time_s"])
    # a minute-long session: 2 x 3.75 s walk + 30 x 1.43 s run + 4 s rest, at the clips' 60 fps
    expected = 2 * 225 / 60 + 30 * 86 / 60 + 4.0
    assert abs(doc["duration_s"] - expected) < 0.1
    assert doc["fps"] == pytest.approx(60, abs=0.01)
    assert np.all(np.diff(t) > 0)
    keys = {s["key"] for s in doc["series"]}
    assert {"power_w_per_kg", "hr_bpm", "nhr", "epoc_ml_kg", "respiration_rate_bpm",
            "mouth_stretch", "mouth_open", "eye_squint", "brows"} <= keys
    w = decode_b64_array(doc["arkit"]["weights"])
    assert w.shape == (len(t), len(doc["arkit"]["names"]))
    assert "mouthStretchLeft" in doc["arkit"]["names"] and np.all((w >= 0) & (w <= 1))
    # what the page shows is what the session holds
    np.testing.assert_allclose(series(doc, "nhr"), server.current.session.physiology.nhr, atol=1e-6)
    assert [c["name"] for c in doc["clips"]] == ["007_04.bvh", "002_03.bvh"]


def test_body_payload(server):
    from winded.preview.model import decode_b64_array

    status, _, data = request(server, "GET", "/api/body")
    assert status == 200
    doc = json.loads(data)
    assert len(doc["clips"]) == 2
    for c in doc["clips"]:
        pos = decode_b64_array(c["positions"])
        assert pos.shape[1:] == (len(c["joints"]), 3) and len(c["parents"]) == len(c["joints"])
        assert pos.shape[0] == pytest.approx(c["clip_duration_s"] * c["fps"], abs=1.5)  # 30 fps
        # a standing human, metres, Y up
        height = np.ptp(pos[0, :, 1])
        assert 1.2 < height < 2.1


def test_head_glb(server, tmp_path):
    import pygltflib

    status, headers, data = request(server, "GET", "/api/head.glb")
    assert status == 200 and headers["Content-Type"] == "model/gltf-binary"
    path = tmp_path / "head.glb"
    path.write_bytes(data)
    gltf = pygltflib.GLTF2().load(str(path))
    names = gltf.meshes[0].extras["targetNames"]
    assert {"jawOpen", "mouthStretchLeft", "eyeSquintRight", "browDownLeft"} <= set(names)
    assert len(gltf.meshes[0].primitives[0].targets) == len(names)


def test_recompute_changes_the_curves(server):
    status, _, data = post_character(server, {"training_level": 10})
    assert status == 200
    fit = json.loads(data)
    status, _, data = post_character(server, {"training_level": 0})
    assert status == 200
    unfit = json.loads(data)
    assert unfit["generation"] > fit["generation"]
    assert unfit["character"]["training_level"] == 0
    # the untrained heart climbs higher for the same minute of motion, and the face strains more
    assert series(unfit, "nhr").max() > series(fit, "nhr").max() + 0.015
    assert series(unfit, "mouth_stretch").mean() > series(fit, "mouth_stretch").mean()
    # GET /api/session now serves the latest result
    doc = json.loads(request(server, "GET", "/api/session")[2])
    assert doc["generation"] == unfit["generation"]


def test_height_rescales_the_body(server):
    from winded.preview.model import decode_b64_array

    _, _, data = post_character(server, {"height": 2.0})
    doc = json.loads(data)
    body = json.loads(request(server, "GET", "/api/body")[2])
    assert body["body_key"] == doc["body_key"]
    tall = np.ptp(decode_b64_array(body["clips"][0]["positions"])[0, :, 1])
    _, _, data = post_character(server, {"height": None})  # back to the skeleton's own height
    assert json.loads(data)["character"]["height"] is None
    body = json.loads(request(server, "GET", "/api/body")[2])
    own = np.ptp(decode_b64_array(body["clips"][0]["positions"])[0, :, 1])
    assert tall > own * 1.05


BAD_BODIES = [
    (b"{not json", 400, "not valid JSON"),
    (b"\xff\xfe{}", 400, "UTF-8"),
    (b"[1, 2]", 400, "JSON object"),
    (json.dumps({"age": 30, "colour": "blue"}).encode(), 400, "unknown field(s) colour"),
    (json.dumps({"age": 500}).encode(), 400, "age"),
    (json.dumps({"age": "old"}).encode(), 400, "age must be a number"),
    (b'{"age": NaN}', 400, "age must be a number"),
    (json.dumps({"mass": -3}).encode(), 400, "mass"),
    (json.dumps({"training_level": 11}).encode(), 400, "training level"),
    (json.dumps({"load_back": 1e9}).encode(), 400, "back"),
    (json.dumps({"expressiveness": [1, 1, 1]}).encode(), 400, "expressiveness"),
    (json.dumps({"expressiveness": "1111"}).encode(), 400, "expressiveness"),
    (json.dumps({"expressiveness": [1, 1, 1, 9]}).encode(), 400, "expressiveness"),
    (json.dumps({"seed": -1}).encode(), 400, "seed"),
    (json.dumps({"seed": True}).encode(), 400, "seed"),
    (json.dumps({"seed": 1.5}).encode(), 400, "seed"),
    (json.dumps({"sex": "robot"}).encode(), 400, "sex"),
    (json.dumps({"sex": 1}).encode(), 400, "sex must be a string"),
    (json.dumps({"heart_model": "magic"}).encode(), 400, "heart model"),
    (json.dumps({"engine": "/etc/passwd"}).encode(), 400, "engine is set on the command line"),
    (json.dumps({"hr_rest": 100, "hr_max": 110}).encode(), 400, "maximal HR"),
]


@pytest.mark.parametrize("body,status,words", BAD_BODIES, ids=[b[2] for b in BAD_BODIES])
def test_bad_character_requests(server, body, status, words):
    before = alive(server)
    got, headers, data = request(server, "POST", "/api/character", body, headers={"Content-Type": "application/json"})
    assert got == status
    msg = json.loads(data)["error"]
    assert words in msg, msg
    assert "\n" not in msg
    after = alive(server)
    assert after["generation"] == before["generation"]  # nothing was recomputed


def test_bad_http_requests(server):
    cases = [
        (("POST", "/api/character", b"{}", {"Content-Type": "text/plain"}), 415),
        (("POST", "/api/character", b"x" * 70000, {"Content-Type": "application/json"}), 413),
        (("POST", "/api/character", b"{}", {"Content-Type": "application/json", "Content-Length": "abc"}), 400),
        (("POST", "/api/character?x=1", b"{}", None), 400),
        (("GET", "/api/character", None, None), 405),
        (("PUT", "/api/session", b"{}", None), 405),
        (("DELETE", "/", None, None), 405),
        (("GET", "/api/session?x=1", None, None), 400),
        (("GET", "/api/nothing", None, None), 404),
        (("GET", "/api/export", None, None), 400),
        (("GET", "/api/export?format=docx", None, None), 400),
        (("GET", "/api/export?format=csv&format=json", None, None), 400),
        (("GET", "/api/export?format=csv&evil=1", None, None), 400),
        # another web site, or a DNS-rebinding name, driving the loopback server
        (("GET", "/api/session", None, {"Host": "evil.example:80"}), 403),
        (("POST", "/api/character", b"{}", {"Content-Type": "application/json", "Origin": "http://evil.example"}), 403),
    ]
    for (method, path, body, headers), status in cases:
        got, _, data = request(server, method, path, body, headers=headers)
        assert got == status, (method, path, headers, got, data[:200])
        assert json.loads(data)["error"]
    alive(server)


def test_no_content_length(server):
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=10)
    conn.putrequest("POST", "/api/character", skip_accept_encoding=True)
    conn.putheader("Content-Type", "application/json")
    conn.endheaders()
    resp = conn.getresponse()
    assert resp.status == 411
    resp.read()
    conn.close()
    alive(server)


TRAVERSALS = [
    "/../../../../etc/passwd",
    "/..%2f..%2f..%2f..%2fetc%2fpasswd",
    "/%2e%2e/%2e%2e/%2e%2e/%2e%2e/etc/passwd",
    "/vendor/../../server.py",
    "/vendor/%2e%2e/%2e%2e/server.py",
    "/..%5c..%5cserver.py",
    "/%00index.html",
    "//etc/passwd",
    "/static/../model.py",
]


@pytest.mark.parametrize("path", TRAVERSALS)
def test_path_traversal(server, path):
    status, _, data = request(server, "GET", path)
    assert status in (400, 404)
    assert b"root:" not in data and b"import" not in data
    alive(server)


def test_static_files(server):
    status, headers, data = request(server, "GET", "/")
    assert status == 200 and headers["Content-Type"].startswith("text/html") and b"importmap" in data
    status, headers, _ = request(server, "GET", "/main.js")
    assert status == 200 and headers["Content-Type"].startswith("text/javascript")
    status, _, data = request(server, "GET", "/vendor/three/build/three.module.js")
    assert status == 200 and b"REVISION" in data


def test_exports_read_back(server, tmp_path):
    from winded.export.curves import read_csv, read_json
    from winded.export.gltf import read_glb_weights
    from winded.export.livelink import read_livelink_csv

    session = server.current.session
    arkit = list(session.arkit_names)
    for fmt, suffix in [("csv", ".csv"), ("json", ".json"), ("glb", ".glb"), ("livelink", ".livelink.csv"),
                        ("blender", ".blender.py")]:
        status, headers, data = request(server, "GET", f"/api/export?format={fmt}")
        assert status == 200, data[:200]
        assert f'filename="winded{suffix}"' in headers["Content-Disposition"]
        path = tmp_path / f"winded{suffix}"
        path.write_bytes(data)
        if fmt in ("csv", "json"):
            table = (read_csv if fmt == "csv" else read_json)(path)
            np.testing.assert_allclose(table.columns["nhr"], session.physiology.nhr, atol=1e-6)
            assert table.meta["character"] == session.character.to_flat()
        elif fmt == "glb":
            names, times, w = read_glb_weights(path)
            k = names.index("mouthStretchLeft")
            np.testing.assert_allclose(w[:, k], np.interp(times, session.time_s, session.arkit_weights[:, arkit.index("mouthStretchLeft")]), atol=1e-4)
        elif fmt == "livelink":
            take = read_livelink_csv(path)  # at the app's 60 fps, whatever the session's rate
            assert take.fps == 60 and take.time_s[-1] == pytest.approx(session.time_s[-1] - session.time_s[0], abs=1 / 60)
            k = list(take.names).index("jawOpen")
            ref = np.interp(take.time_s, session.time_s - session.time_s[0], session.arkit_weights[:, arkit.index("jawOpen")])
            np.testing.assert_allclose(take.weights[:, k], ref, atol=2e-3)
        else:
            assert "bpy" in data.decode()


def test_character_file(server, tmp_path):
    from winded.character import load_character

    _, _, data = post_character(server, {"age": 55, "mass": 92.5, "load_left": 4, "expressiveness": [1.5, 0.5, 1, 2], "seed": 7})
    assert json.loads(data)["character"]["age"] == 55
    for fmt in ("toml", "json"):
        status, headers, data = request(server, "GET", f"/api/character.{fmt}")
        assert status == 200 and f'filename="character.{fmt}"' in headers["Content-Disposition"]
        path = tmp_path / f"c.{fmt}"
        path.write_bytes(data)
        assert load_character(path).to_flat() == server.current.character.to_flat()


def test_superseded_requests_are_bounded(server):
    """Many changes at once: each is answered (done or superseded), one runs and one waits at a
    time, and the last request's character wins."""
    n = 6
    results = [None] * n
    barrier = threading.Barrier(n)

    def send(i):
        barrier.wait()
        time.sleep(0.002 * i)  # arrive in order i
        results[i] = post_character(server, {"training_level": float(i), "seed": 100 + i})

    before = alive(server)
    threads = [threading.Thread(target=send, args=(i,)) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    docs = [json.loads(r[2]) for r in results]
    assert all(r[0] == 200 for r in results)
    statuses = [d.get("status", "done") for d in docs]
    assert set(statuses) <= {"done", "superseded"}
    after = alive(server)
    assert after["requested"] - before["requested"] == n
    assert (after["completed"] - before["completed"]) + (after["superseded"] - before["superseded"]) == n
    # the newest request is never superseded, and its result is what the server now holds
    newest = max(range(n), key=lambda i: docs[i].get("generation", -1) if statuses[i] == "done" else -1)
    assert after["generation"] == docs[newest]["generation"] == after["requested"]
    assert server.current.character.seed == docs[newest]["character"]["seed"]


def test_recomputer_supersedes_running_and_waiting():
    """The recomputer with a computation that reports progress: a newer request stops the
    running one at its next report and replaces the waiting one."""
    from winded.preview.recompute import Recomputer

    started = threading.Event()
    release = threading.Event()

    def compute(arg, check, generation):
        started.set()
        if arg == "slow":
            release.wait(5)   # busy without reporting progress
        check("step", 0.0)
        return arg.upper()

    r = Recomputer(compute)
    out = {}
    t1 = threading.Thread(target=lambda: out.__setitem__("a", r.submit("slow")))
    t1.start()
    assert started.wait(5)
    t2 = threading.Thread(target=lambda: out.__setitem__("b", r.submit("b")))
    t2.start()
    time.sleep(0.05)
    t3 = threading.Thread(target=lambda: out.__setitem__("c", r.submit("c")))
    t3.start()
    time.sleep(0.05)
    release.set()
    for t in (t1, t2, t3):
        t.join(10)
    r.close()
    assert out["a"].status == "superseded"   # stopped while running
    assert out["b"].status == "superseded"   # replaced while waiting
    assert out["c"].status == "done" and out["c"].result == "C" and out["c"].generation == 3
    assert r.completed == 1 and r.superseded == 2


def test_cli_serves_the_builtin_workout():
    proc = subprocess.Popen([sys.executable, "-m", "winded", "preview", "--no-open", "--port", "0",
                             "--training-level", "3"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith("winded preview: http://127.0.0.1:"), (line, proc.stderr.read() if proc.poll() is not None else "")
        url = line.split(": ", 1)[1].strip()
        port = int(url.rsplit(":", 1)[1].strip("/"))
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
        conn.request("GET", "/api/session")
        doc = json.loads(conn.getresponse().read())
        assert doc["clips"][0]["name"] == "built-in workout"
        assert doc["character"]["training_level"] == 3
        assert doc["duration_s"] > 60
    finally:
        proc.terminate()
        proc.wait(10)


def test_cli_bad_options():
    for args, words in [(["--age", "500"], "age"), (["--port", "70000"], "--port"),
                        (["/no/such/clip.bvh"], "no such clip file")]:
        proc = subprocess.run([sys.executable, "-m", "winded", "preview", "--no-open", *args],
                              capture_output=True, text=True, timeout=60)
        assert proc.returncode == 2, proc.stderr
        assert proc.stderr.startswith("winded: error:") and words in proc.stderr
        assert "Traceback" not in proc.stderr


# issue #12: Content-Length '5_0' was read as 50 (int() takes underscores) and a body shorter
# than its length gave a 500 after 30 s; now 400 / 408, and the server keeps serving
def _raw(srv, data: bytes, *, half_close: bool):
    import socket
    with socket.create_connection(("127.0.0.1", srv.port), timeout=120) as s:
        s.sendall(data)
        if half_close:
            s.shutdown(socket.SHUT_WR)
        reply = b""
        while chunk := s.recv(65536):
            reply += chunk
    return int(reply.split(b" ", 2)[1]), reply


def _post_head(srv, length: str) -> bytes:
    return (f"POST /api/character HTTP/1.1\r\nHost: 127.0.0.1:{srv.port}\r\nContent-Type: application/json\r\n"
            f"Content-Length: {length}\r\n\r\n").encode()


@pytest.mark.parametrize("length", ["5_0", "+50", " 50x", "-1", "٥٠", "1e3"])
def test_content_length_must_be_digits(server, length):
    status, reply = _raw(server, _post_head(server, length) + b'{"age": 40}' + b" " * 39, half_close=True)
    assert status == 400 and b"bad Content-Length" in reply, reply
    alive(server)


def test_two_different_content_lengths_are_refused(server):
    data = _post_head(server, "11").replace(b"\r\n\r\n", b"\r\nContent-Length: 12\r\n\r\n") + b'{"age": 40}'
    status, reply = _raw(server, data, half_close=True)
    assert status == 400 and b"different Content-Length" in reply, reply


def test_short_body_closed_early_is_400(server):
    status, reply = _raw(server, _post_head(server, "50") + b'{"age": 40}', half_close=True)
    assert status == 400 and b"Content-Length announced 50" in reply, reply
    alive(server)


def test_short_body_left_waiting_is_408(server):
    handler = server.httpd.RequestHandlerClass
    saved = handler.timeout
    handler.timeout = 1.0  # the read timeout of new connections (30 s in service)
    try:
        status, reply = _raw(server, _post_head(server, "50") + b'{"age": 40}', half_close=False)
    finally:
        handler.timeout = saved
    assert status == 408 and b"less than the 50 bytes" in reply, reply
    alive(server)


@pytest.mark.parametrize("body, words", [
    (b'{"seed": ' + b"9" * 5000 + b"}", b"integer of 5000 digits"),
    (b"[" * 30_000 + b"]" * 30_000, b"nested too deep"),  # under the 64 KiB body limit
    (b'{"training-level": 3, "training_level": 4}', b"given twice"),
])
def test_hostile_json_bodies_are_400(server, body, words):
    status, headers, data = request(server, "POST", "/api/character", body, headers={"Content-Type": "application/json"})
    assert status == 400 and words in data, data
