"""``anklerehab studio`` without a browser (the browser tests are tests/test_studio_browser.py): the
element curves from the model's Functions, snapping and its refusals, commit = rebuild, undo, save
with provenance that ``attachments validate`` accepts and ``--attachments`` reproduces, and the token
gate refusing what lacks the token."""
import http.client
import json
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

import anklerehab.cli as cli
from anklerehab.studio.session import StudioSession
from biomech.model import build_default_model, element_function
from cli_run import run_cli


@pytest.fixture(scope="module")
def session():
    return StudioSession()


def test_element_function_is_the_models_lengths_moment_arms_and_tensions(model):
    q = np.radians([12.0, -6.0])
    static = model.static(q)
    L_lig, L_mus = (np.asarray(v).ravel() for v in model.f_lengths(q, model.p_nominal))
    R_lig, R_mus = (np.asarray(v) for v in model.f_moment_arms(q, model.p_nominal))
    for pth in model.paths:
        L, R, F = (np.asarray(v).ravel() for v in element_function(model, pth.name)(q, pth.points_G0.ravel(),
                                                                                     model.p_nominal))
        if pth.kind == "ligament":
            k = model.ligament_names.index(pth.name)
            want = L_lig[k], R_lig[k], static["ligament_tension_N"][pth.name]
        else:
            k = model.muscle_names.index(pth.name)
            want = L_mus[k], R_mus[k], static["muscle_force_N"][pth.name]
        assert L[0] == pytest.approx(want[0], abs=1e-12)
        np.testing.assert_allclose(R, want[1], atol=1e-12)
        assert F[0] == pytest.approx(want[2], abs=1e-9)


def test_curves_over_the_range_match_the_model_and_its_rest_length(session):
    m = session.model
    c = session.curves("CFL")
    assert c.rest_length_m == pytest.approx(m.param("ligaments.CFL.rest_length_m"), abs=1e-12)
    k = m.ligament_names.index("CFL")
    for i, sweep in enumerate(("ankle", "subtalar")):
        q = session.sweeps[sweep]
        L = np.asarray(m.f_lengths.map(q.shape[1])(q, m.p_nominal)[0])[k]
        R = np.asarray(m.f_moment_arms(q[:, 7], m.p_nominal)[0])[k, i]
        T = np.asarray(m.f_static.map(q.shape[1])(q, m.p_nominal)[0])[k]
        np.testing.assert_allclose(c.length_m[sweep], L, atol=1e-12)
        assert c.moment_arm_m[sweep][7] == pytest.approx(R, abs=1e-12)
        np.testing.assert_allclose(c.force_N[sweep], T, atol=1e-9)
        np.testing.assert_allclose(c.passive_moment_Nm[sweep], session.passive_curves()[sweep], atol=1e-9)


def test_a_dragged_point_snaps_and_its_live_curves_are_the_rebuilt_models():
    s = StudioSession()
    pts = s.points_G0("CFL")
    target = pts[0] + np.array([0.0, 0.003, 0.002])  # off the fibula: snapped back onto it
    snap = s.snap("CFL", 0, target)
    assert snap["problem"] is None and snap["bone"] == "fibula"
    bone_point = s.anatomy.to_bone("fibula", snap["snapped_G0"])
    assert s.anatomy.bones["fibula"].closest_point(bone_point)[1] < 1e-9  # on the surface
    assert snap["distance_m"] == pytest.approx(np.linalg.norm(s.anatomy.to_bone("fibula", target) - bone_point), abs=1e-9)
    moved = pts.copy()
    moved[0] = snap["snapped_G0"]
    live = s.curves("CFL", moved)
    assert live.rest_length_m != pytest.approx(s.model.param("ligaments.CFL.rest_length_m"), abs=1e-7)
    s.commit("CFL", 0, target)
    rebuilt = s.curves("CFL")
    assert rebuilt.rest_length_m == pytest.approx(s.model.param("ligaments.CFL.rest_length_m"), abs=1e-12)
    assert live.rest_length_m == pytest.approx(rebuilt.rest_length_m, abs=1e-12)
    for sweep in ("ankle", "subtalar"):
        np.testing.assert_allclose(live.length_m[sweep], rebuilt.length_m[sweep], atol=1e-12)
        np.testing.assert_allclose(live.force_N[sweep], rebuilt.force_N[sweep], atol=1e-8)
        np.testing.assert_allclose(live.passive_moment_Nm[sweep], rebuilt.passive_moment_Nm[sweep], atol=1e-8)
    assert s.undo().element == "CFL"
    np.testing.assert_allclose(s.points_G0("CFL"), pts, atol=1e-15)
    assert not s.undo_stack and s.undo() is None


def test_a_point_dragged_too_far_off_its_bone_is_refused():
    s = StudioSession()
    origin = s.points_G0("CFL")[0]
    far = origin + np.array([-0.03, 0.0, 0.0])  # 3 cm lateral of the malleolus: in the air
    snap = s.snap("CFL", 0, far)
    assert snap["distance_m"] > 0.02 and "snapping moves a point at most" in snap["problem"]
    with pytest.raises(Exception, match="snapping moves a point at most"):
        s.commit("CFL", 0, far)
    up = s.snap("CFL", 0, origin + np.array([0.0, 0.0, -0.05]))  # on the fibula, 5 cm up: the CFL would be 73 mm
    assert up["distance_m"] < 0.01 and "outside the plausible" in up["problem"]
    assert not s.edits


def test_save_writes_provenance_that_validate_accepts_and_attachments_reproduces(capsys, tmp_path):
    s = StudioSession()
    moved = s.points_G0("ATaFL")[1] + np.array([0.002, 0.001, 0.0])
    edit = s.commit("ATaFL", 1, moved)
    out = tmp_path / "mine.yaml"
    assert s.save(out) == out and not s.dirty
    saved = yaml.safe_load(out.read_text())
    point = next(e for e in saved["ligaments"] if e["name"] == "ATaFL")["points"][1]
    assert "edited in studio" in point["note"] and edit.date in point["note"]
    assert str(round(edit.previous_m[0], 6)) in point["note"]
    code, _, err = run_cli(capsys, "attachments", "validate", str(out))
    assert code == 0, err
    code, text, err = run_cli(capsys, "lengths", "--ankle", "10", "--subtalar", "5", "--attachments", str(out), "--json")
    assert code == 0, err
    cli_lengths = json.loads(text)
    studio = s.at_pose(np.radians([10.0, 5.0]))
    for kind in ("ligaments", "muscles"):
        for name, v in cli_lengths[kind].items():
            assert v["length_m"] == pytest.approx(studio[kind][name]["length_m"], abs=1e-12)
    default = build_default_model()
    L_default = np.asarray(default.f_lengths(np.radians([10.0, 5.0]), default.p_nominal)[0]).ravel()[0]
    assert abs(cli_lengths["ligaments"]["ATaFL"]["length_m"] - L_default) > 1e-4  # the edit shows


def test_the_package_defaults_are_never_saved_over(tmp_path):
    from anklecore.errors import AnkleRehabError
    from geometry.attachments import DEFAULT_PATH

    s = StudioSession()
    with pytest.raises(AnkleRehabError, match="package's own data"):
        s.save(DEFAULT_PATH)
    with pytest.raises(AnkleRehabError, match="no attachment file"):
        s.save(None)


def test_attachments_option_is_on_every_command_that_takes_model():
    def walk(group, prefix=()):
        for name, cmd in group.commands.items():
            if hasattr(cmd, "commands"):
                yield from walk(cmd, prefix + (name,))
            else:
                yield prefix + (name,), cmd

    with_model = [(path, {o for p in cmd.params for o in p.opts}) for path, cmd in walk(cli.main_group)]
    with_model = [(path, opts) for path, opts in with_model if "--model" in opts]
    assert len(with_model) >= 10
    for path, opts in with_model:
        assert "--attachments" in opts, path


# ---- the gate ------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def gate():
    """A gate in front of a tiny HTTP server standing in for viser (the browser tests use viser)."""
    import http.server
    import threading

    class Hello(http.server.BaseHTTPRequestHandler):
        def do_GET(self):
            body = b"viewer"
            self.send_response(200)
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args):
            pass

    upstream = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Hello)
    threading.Thread(target=upstream.serve_forever, daemon=True).start()
    from anklerehab.studio.gate import TokenGate

    g = TokenGate(upstream.server_address[1]).start()
    yield g
    g.stop()
    upstream.shutdown()


def request(gate, path, headers=None):
    conn = http.client.HTTPConnection("127.0.0.1", gate.port, timeout=5)
    conn.request("GET", path, headers=headers or {})
    r = conn.getresponse()
    out = r.status, dict(r.getheaders()), r.read()
    conn.close()
    return out


def test_gate_refuses_requests_without_the_token(gate):
    for path, headers in (("/", {}), ("/?token=wrong", {}), ("/index.html", {"Cookie": "anklerehab_studio_token=x"}),
                          ("/", {"Upgrade": "websocket", "Connection": "Upgrade", "Sec-WebSocket-Version": "13",
                                 "Sec-WebSocket-Key": "dGhlIHNhbXBsZSBub25jZQ=="})):
        status, _, body = request(gate, path, headers)
        assert status == 403 and b"viewer" not in body, (path, headers)


def test_gate_lets_the_token_through_once_and_then_its_cookie(gate):
    status, headers, _ = request(gate, f"/?token={gate.token}")
    assert status == 303 and headers["Location"] == "/"
    cookie = headers["Set-Cookie"].split(";")[0]
    assert "HttpOnly" in headers["Set-Cookie"] and "SameSite=Strict" in headers["Set-Cookie"]
    status, _, body = request(gate, "/", {"Cookie": cookie})
    assert status == 200 and body == b"viewer"
    # a page elsewhere (DNS rebinding) does not get through even with the cookie
    status, _, _ = request(gate, "/", {"Cookie": cookie, "Host": f"evil.example:{gate.port}"})
    assert status == 403


def test_studio_command_prints_a_loopback_url_with_a_token(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "anklerehab.cli", "studio", "--no-browser", "--serve-seconds", "60"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()  # blocks until the studio is up (bounded: --serve-seconds)
        assert line.startswith("anklerehab studio: http://127.0.0.1:"), (line, proc.stderr.read() if proc.poll() else "")
        url = line.split(": ", 1)[1].strip()
        port = int(url.split(":")[2].split("/")[0])
        token = url.split("token=")[1]
        assert len(token) >= 24
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
        conn.request("GET", "/")
        assert conn.getresponse().status == 403
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
        conn.request("GET", "/", headers={"Cookie": f"anklerehab_studio_token={token}"})
        r = conn.getresponse()
        assert r.status == 200 and b"<html" in r.read().lower()
        # viser's own internal port (any other listening port of the process) refuses what did not
        # come through the gate, page and websocket alike, even with the token
        import psutil

        ports = {c.laddr.port for c in psutil.Process(proc.pid).net_connections(kind="tcp")
                 if c.status == psutil.CONN_LISTEN} - {port}
        assert ports, "the viewer's internal port was not found"
        for internal in ports:
            for headers in ({}, {"Cookie": f"anklerehab_studio_token={token}"},
                            {"Upgrade": "websocket", "Connection": "Upgrade", "Sec-WebSocket-Version": "13",
                             "Sec-WebSocket-Key": "dGhlIHNhbXBsZSBub25jZQ=="}):
                conn = http.client.HTTPConnection("127.0.0.1", internal, timeout=5)
                conn.request("GET", "/", headers=headers)
                assert conn.getresponse().status == 403, (internal, headers)
    finally:
        proc.terminate()
        proc.wait(timeout=20)
