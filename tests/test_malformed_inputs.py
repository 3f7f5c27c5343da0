"""Issue 15's must-show table: malformed command lines and input files across every command, each
refused before any work with exit status 2, one stderr line ``error: ...`` naming what is wrong, no
traceback, no hang, nothing written. The table is docs/malformed_inputs.md; regenerate it with
``python tests/test_malformed_inputs.py`` (a test checks the committed one is current).

Every case must be refused before any long computation (that is the point), so this file is fast.
The per-case time bound is only a hang guard (a hung case is reported, the suite does not wait).
"""
from __future__ import annotations

import contextlib
import io
import os
import socket
import sys
import threading
from pathlib import Path

import pytest

TABLE = Path(__file__).resolve().parents[1] / "docs" / "malformed_inputs.md"
HANG_GUARD_S = 120.0          # a case still running after this is a hang (none should come close)
CONNECT_TIMEOUT = "1"         # the scheduler cases' --connect-timeout (s)

# placeholders in the command lines, replaced by paths in the case's folder
NOT_UTF8, MISSING, FOLDER, AFILE, CORRUPT_YAML, CORRUPT_JSON, EMPTY, LIST_YAML = (
    "{not_utf8}", "{missing}", "{folder}", "{afile}", "{corrupt_yaml}", "{corrupt_json}", "{empty}", "{list_yaml}")
PROC = "/proc/anklerehab-none/out"          # cannot be made, even by root
UNDER_FILE = "{afile}/sub"                   # a folder under a regular file
SILENT, GARBAGE, CLOSED = "{silent}", "{garbage}", "{closed}"


def _folder_outputs(prefix: list[str], option: str = "--out") -> list[tuple[list[str], str]]:
    return [(prefix + [option, PROC], PROC), (prefix + [option, UNDER_FILE], "sub"),
            (prefix + [option, AFILE], "afile")]


def _file_outputs(prefix: list[str], suffix: str, option: str = "--out") -> list[tuple[list[str], str]]:
    return [(prefix + [option, PROC + suffix], PROC), (prefix + [option, UNDER_FILE + suffix], "sub"),
            (prefix + [option, FOLDER], "folder")]


def cases() -> list[tuple[list[str], str]]:
    """(command line, a text the error line must contain: the option, file or value at fault)."""
    c: list[tuple[list[str], str]] = []
    add = c.append
    # top level
    add((["no-such-command"], "no-such-command"))
    add((["--bogus", "model", "info"], "--bogus"))
    add((["-v", "-q", "model", "info"], "--quiet"))
    # model info / lengths / wrench
    for knee, want in (("nan", "--knee"), ("200", "--knee"), ("abc", "--knee"), ("-inf", "--knee")):
        add((["model", "info", "--knee", knee], want))
    add((["model", "info", "--side", "up"], "--side"))
    c += [(["model", "info", "--model", p], p.strip("{}")) for p in (MISSING, NOT_UTF8, CORRUPT_YAML, FOLDER)]
    for ankle in ("nan", "inf", "abc", "1e400", "-nan"):
        add((["lengths", "--ankle", ankle, "--subtalar", "0"], "--ankle"))
    add((["lengths", "--ankle", "0"], "--subtalar"))
    add((["lengths", "--ankle", "80", "--subtalar", "0"], "theta_a = 80"))
    add((["wrench", "--ankle", "0", "--subtalar", "-inf"], "--subtalar"))
    add((["wrench", "--ankle", "0", "--subtalar", "0", "--knee", "-5"], "--knee"))
    add((["wrench", "--ankle", "0", "--subtalar", "0", "--model", NOT_UTF8], "not_utf8"))
    # model passive / simulate
    ok_out = ["--out", "{new}/out"]
    add((["passive", "--direction", "sideways"] + ok_out, "--direction"))
    for opt, v in (("--peak", "nan"), ("--peak", "0"), ("--peak", "1e6"), ("--rate", "inf"), ("--rate", "-1")):
        add((["passive", "--direction", "flexion", opt, v] + ok_out, opt))
    c += _folder_outputs(["passive", "--direction", "flexion"])
    add((["simulate", "--activate", " "] + ok_out, "--activate"))
    add((["simulate", "--activate", "SOL,QUAD"] + ok_out, "QUAD"))
    for v in ("nan", "1e9", "0", "-1"):
        add((["simulate", "--activate", "A", "--duration", v] + ok_out, "--duration"))
    c += _folder_outputs(["simulate", "--activate", "A"])
    # attachments
    c += [(["attachments", "list", "--file", p], p.strip("{}")) for p in (MISSING, NOT_UTF8, CORRUPT_YAML, EMPTY, LIST_YAML)]
    add((["attachments", "list", "--mesh", "talus"], "--mesh"))
    add((["attachments", "list", "--mesh", "knee=x.stl"], "knee"))
    add((["attachments", "list", "--mesh-units", "km"], "--mesh-units"))
    add((["attachments", "show", "NOPE"], "NOPE"))
    add((["attachments", "show", "CFL", "--file", NOT_UTF8], "not_utf8"))
    set_cmd = ["attachments", "set", "CFL", "--point", "1", "--bone", "foot", "--position", "0,0,0"]
    add((set_cmd, "--out"))
    c += _file_outputs(set_cmd, ".yaml")
    add((set_cmd[:-1] + ["1,2", "--out", "{new}/a.yaml"], "--position"))
    add((set_cmd[:-1] + ["nan,0,0", "--out", "{new}/a.yaml"], "--position"))
    add((set_cmd[:-1] + ["1,2,x", "--out", "{new}/a.yaml"], "--position"))
    add((["attachments", "set", "CFL", "--point", "-1", "--bone", "foot", "--position", "0,0,0", "--out", "{new}/a.yaml"],
         "--point"))
    add((set_cmd + ["--units", "km", "--out", "{new}/a.yaml"], "--units"))
    add((set_cmd + ["--file", NOT_UTF8, "--out", "{new}/a.yaml"], "not_utf8"))
    c += [(["attachments", "validate", p], p.strip("{}")) for p in (MISSING, NOT_UTF8, CORRUPT_YAML, FOLDER)]
    # plan
    p_out = ["--out", "{new}/p.json"]
    for opt, v in (("--duration", "1e7"), ("--duration", "nan"), ("--duration", "inf"), ("--duration", "-3"),
                   ("--duration", "0"), ("--duration", "601"), ("--hold", "nan"), ("--hold", "1e9"),
                   ("--segments", "1"), ("--segments", "1000"), ("--segments", "x"), ("--intervals", "3"),
                   ("--intervals", "1000000000"), ("--knee", "nan"), ("--method", "x"), ("--exercise", "x"),
                   ("--scheme", "euler")):
        add((["plan", opt, v] + p_out, opt))
    for opt, v in (("--from", "nan,0"), ("--from", "1"), ("--from", "1,2,3"), ("--to", "inf,0"), ("--to", "a,b")):
        add((["plan", opt, v] + p_out, opt))
    add((["plan", "--method", "collocation", "--exercise", "waypoints", "--via", "a;b"] + p_out, "--via"))
    add((["plan", "--method", "collocation", "--exercise", "circumduction", "--amplitude", "nan,1"] + p_out, "--amplitude"))
    add((["plan", "--method", "collocation", "--exercise", "dorsi_plantar", "--to", "1,1"] + p_out, "--to"))
    add((["plan", "--method", "collocation", "--exercise", "hold", "--duration", "500", "--hold", "200"] + p_out,
         "--duration + --hold"))
    c += _file_outputs(["plan"], ".json")
    c += [(["plan", "--weights", p] + p_out, p.strip("{}")) for p in (MISSING, NOT_UTF8, CORRUPT_YAML, LIST_YAML, EMPTY)]
    c += [(["plan", "--method", "collocation", "--limits", p] + p_out, p.strip("{}")) for p in (NOT_UTF8, CORRUPT_YAML)]
    add((["plan", "--model", NOT_UTF8] + p_out, "not_utf8"))
    # export
    c += [(["export", p, "--format", "csv", "--out", "{new}/x.csv"], p.strip("{}"))
          for p in (MISSING, NOT_UTF8, CORRUPT_JSON, EMPTY, LIST_YAML, FOLDER)]
    add((["export", CORRUPT_JSON, "--format", "xls", "--out", "{new}/x.csv"], "--format"))
    c += _file_outputs(["export", CORRUPT_JSON, "--format", "csv"], ".csv")
    r2 = ["export", CORRUPT_JSON, "--format", "ros2"]
    x_out = ["--out", "{new}/x.yaml"]
    for names, want in (("a,a,b,c", "'a' is given twice"), ("1x,b,c,d", "'1x'"), ("a;b;c;d", "'a;b;c;d'"),
                        ("a,b c,d,e", "'b c'"), ("", "--joint-names")):
        add((r2 + ["--joint-names", names] + x_out, want))
    add((r2 + ["--joints", "ankle", "--joint-names", "a,b,c"] + x_out, "expected 2"))
    add((r2 + ["--joints", "knee"] + x_out, "--joints"))
    add((r2 + ["--positions", "inches"] + x_out, "--positions"))
    add((r2 + ["--joints", "ankle", "--positions", "length"] + x_out, "--positions"))
    add((["export", CORRUPT_JSON, "--format", "csv", "--joints", "ankle", "--out", "{new}/x.csv"], "--joints"))
    add((["export", CORRUPT_JSON, "--format", "mot", "--joint-names", "a,b", "--out", "{new}/x.mot"], "--joint-names"))
    # sensitivity
    s_out = ["--out", "{new}/sens"]
    for opt, v in (("--spread", "nan"), ("--spread", "2"), ("--spread", "inf"), ("--samples", "0"),
                   ("--samples", "1000000000"), ("--samples", "x"), ("--seed", "-1"), ("--grid-points", "0"),
                   ("--connect-timeout", "nan"), ("--connect-timeout", "0"), ("--connect-timeout", "1e9"),
                   ("--workers", "0"), ("--chunk-size", "0"), ("--method", "x"), ("--knee", "inf")):
        add((["sensitivity", opt, v] + s_out, opt.lstrip("-")))
    add((["sensitivity", "--ankle", "nan", "--subtalar", "0"] + s_out, "--ankle"))
    add((["sensitivity", "--ankle", "10"] + s_out, "--ankle"))
    add((["sensitivity", "--model", NOT_UTF8] + s_out, "not_utf8"))
    for addr in (SILENT, GARBAGE, CLOSED):
        add((["sensitivity", "--scheduler", addr, "--connect-timeout", CONNECT_TIMEOUT] + s_out, "cannot connect within 1 s"))
    add((["sensitivity", "--scheduler", "udp://127.0.0.1:1"] + s_out, "--scheduler"))
    c += _folder_outputs(["sensitivity"])
    # robot
    for opt, v in (("--x", "nan"), ("--y", "inf"), ("--z", "abc"), ("--x", "400")):
        add((["robot", "ik", opt, v], opt))
    c += [(["robot", "ik", "--platform-file", p], p.strip("{}")) for p in (MISSING, NOT_UTF8, CORRUPT_YAML)]
    for v in ("nan", "-1", "0"):
        add((["robot", "workspace", "--force-max", v, "--out", "{new}/ws"], "--force-max"))
    add((["robot", "workspace", "--platform-file", NOT_UTF8, "--out", "{new}/ws"], "not_utf8"))
    c += _folder_outputs(["robot", "workspace"])
    r_out = ["--out", "{new}/sim"]
    for opt, vals in (("--duration", ["nan"]), ("--duration", ["0"]), ("--duration", ["1e6"]), ("--hold", ["nan"]),
                      ("--period", ["inf"]), ("--amplitude", ["nan", "0", "0"]), ("--amplitude", ["90", "0", "0"]),
                      ("--offset-mm", ["nan", "0", "0"]), ("--offset-mm", ["1e9", "0", "0"]), ("--amplitude", ["1", "2"])):
        add((["robot", "simulate", opt, *vals] + r_out, opt))
    c += _folder_outputs(["robot", "simulate", "--duration", "0.1"])
    add((["robot", "picture", "--out", "{new}/model.txt"], "model.txt"))
    add((["robot", "picture", "--out", "{new}/model"], "suffix"))
    c += _file_outputs(["robot", "picture"], ".png")
    add((["robot", "picture", "--side", "up", "--out", "{new}/m.png"], "--side"))
    u_out = ["--out", "{new}/robot.urdf"]
    add((["robot", "urdf"], "--out"))
    c += _file_outputs(["robot", "urdf"], ".urdf")
    add((["robot", "urdf", "--joint-names", "a,b"] + u_out, "expected 4"))
    add((["robot", "urdf", "--joint-names", "a,b,c,a"] + u_out, "'a' is given twice"))
    add((["robot", "urdf", "--joint-names", "a,b,c,d-1"] + u_out, "'d-1'"))
    add((["robot", "urdf", "--joint-names", "platform_euler_x,b,c,d"] + u_out, "platform_euler_x"))
    add((["robot", "urdf", "--positions", "mm"] + u_out, "--positions"))
    c += [(["robot", "urdf", "--platform-file", p] + u_out, p.strip("{}")) for p in (MISSING, NOT_UTF8, CORRUPT_YAML)]
    # robot serve (the emulator: refused before it builds or binds anything)
    add((["robot", "serve"], "--sim"))
    for opt, v in (("--port", "70000"), ("--port", "x"), ("--port", "-1"), ("--bind", "8.8.8.8.8"),
                   ("--bind", "localhost"), ("--knee", "nan"), ("--command-timeout", "0"),
                   ("--command-timeout", "nan"), ("--duration", "0"), ("--duration", "inf")):
        add((["robot", "serve", "--sim", opt, v], opt))
    c += [(["robot", "serve", "--sim", "--patient", p], p.strip("{}")) for p in (MISSING, NOT_UTF8, CORRUPT_YAML)]
    # execute
    e_ok = ["execute", CORRUPT_JSON, "--sim", "--out", "{new}/ex"]
    for v in ("tcp://127.0.0.1:5", "udp://127.0.0.1", "udp://127.0.0.1:0", "udp://127.0.0.1:99999", "udp://:5",
              "127.0.0.1:5"):
        add((["execute", CORRUPT_JSON, "--robot", v, "--out", "{new}/ex"], "--robot"))
    add((["execute", CORRUPT_JSON, "--sim", "--robot", "udp://127.0.0.1:5", "--out", "{new}/ex"], "not both"))
    add((["execute", CORRUPT_JSON, "--out", "{new}/ex"], "--sim"))
    for opt, v in (("--capability", "nan"), ("--capability", "2"), ("--iterations", "0"), ("--iterations", "1000"),
                   ("--ankle-offset-mm", "nan,0,0"), ("--ankle-offset-mm", "1,2"), ("--ankle-offset-mm", "100,0,0"),
                   ("--controller", "x"), ("--mode", "x"), ("--knee", "inf")):
        add((e_ok + [opt, v], opt))
    c += [(["execute", p, "--sim", "--out", "{new}/ex"], p.strip("{}")) for p in (MISSING, NOT_UTF8, CORRUPT_JSON, EMPTY, FOLDER)]
    c += _folder_outputs(["execute", CORRUPT_JSON, "--sim"])
    # assess
    a_ok = ["assess", "--sim", "--out", "{new}/as"]
    add((["assess", "--out", "{new}/as"], "--sim"))
    for opt, v in (("--sensor-noise", "nan"), ("--sensor-noise", "-1"), ("--moment-limit", "nan"), ("--moment-limit", "1000"),
                   ("--directions", "XX"), ("--directions", ","), ("--patient-rest-length", "CFL"),
                   ("--patient-rest-length", "CFL=nan"), ("--patient-rest-length", "CFL=5"), ("--knee", "nan")):
        add((a_ok + [opt, v], opt))
    c += _folder_outputs(["assess", "--sim"])
    # calibrate
    c += [(["calibrate", p, "--out", "{new}/personal.yaml"], p.strip("{}")) for p in (MISSING, NOT_UTF8, EMPTY, FOLDER)]
    c += _file_outputs(["calibrate", CORRUPT_YAML], ".yaml")
    add((["calibrate", CORRUPT_YAML, "--knee", "nan", "--out", "{new}/personal.yaml"], "--knee"))
    # validate
    c += _folder_outputs(["validate"])
    add((["validate", "--references", MISSING, "--out", "{new}/val"], "missing"))
    add((["validate", "--knee", "nan", "--out", "{new}/val"], "--knee"))
    add((["validate", "--model", NOT_UTF8, "--out", "{new}/val"], "not_utf8"))
    # run
    c += _folder_outputs(["run"])
    # key, sign, verify
    c += _file_outputs(["key", "init"], ".key", option="--key")
    c += [(["key", "show", "--key", p], p.strip("{}")) for p in (MISSING, NOT_UTF8, FOLDER)]
    c += [(["sign", p, "--key", "{key}"], p.strip("{}")) for p in (MISSING, NOT_UTF8, CORRUPT_JSON, FOLDER)]
    add((["sign", CORRUPT_JSON, "--key", MISSING], "missing"))
    c += [(["verify", p, "--key", "{key}"], p.strip("{}")) for p in (MISSING, NOT_UTF8, CORRUPT_JSON)]
    add((["verify", CORRUPT_JSON, "--key", NOT_UTF8], "not_utf8"))
    # model export / compare-osim (OpenSim; every case is refused before OpenSim is started)
    add((["model", "export", "--format", "bogus", "--out", "x.osim"], "--format"))
    c += [(["model", "export", "--format", "osim", "--out", out], want) for out, want in
          ((PROC + ".osim", "/proc/anklerehab-none"), (UNDER_FILE + ".osim", "afile"), (FOLDER, "folder"),
           ("plain.txt", ".osim"))]
    add((["model", "export", "--format", "osim", "--out", "y.osim", "--mesh-format", "xyz"], "--mesh-format"))
    add((["model", "export", "--format", "osim", "--out", "y.osim", "--knee", "nan"], "--knee"))
    add((["model", "export", "--format", "osim", "--out", "y.osim", "--model", MISSING], "missing"))
    c += [(["model", "compare-osim", p], p.strip("{}")) for p in (MISSING, FOLDER)]
    # --attachments (every model command; refused while the options are read)
    c += [(["lengths", "--ankle", "0", "--subtalar", "0", "--attachments", p], p.strip("{}"))
          for p in (MISSING, NOT_UTF8, CORRUPT_YAML, EMPTY, LIST_YAML, FOLDER)]
    add((["wrench", "--ankle", "0", "--subtalar", "0", "--attachments", CORRUPT_YAML], "corrupt_yaml"))
    # studio (every case is refused before the server starts)
    st = ["studio", "--no-browser", "--serve-seconds", "1"]
    for opt, v in (("--port", "70000"), ("--port", "-1"), ("--port", "abc"), ("--knee", "nan"), ("--knee", "200"),
                   ("--side", "up"), ("--serve-seconds", "0")):
        add((st + [opt, v], opt))
    c += [(st + ["--plan", p], p.strip("{}")) for p in (MISSING, NOT_UTF8, CORRUPT_JSON, EMPTY, FOLDER)]
    c += [(st + ["--attachments", p], p.strip("{}")) for p in (MISSING, NOT_UTF8, CORRUPT_YAML, EMPTY, FOLDER)]
    add((st + ["--model", NOT_UTF8], "not_utf8"))
    add((st + ["--execution", FOLDER], "--execution"))
    add((st + ["--plan", CORRUPT_JSON, "--execution", FOLDER], "corrupt_json"))
    add((st + ["--save-to", FOLDER], "folder"))
    add((st + ["--save-to", PROC + ".yaml"], PROC))
    # model import (a subject's .osim; refused before OpenSim is started)
    c += [(["model", "import", p, "--out", "s.yaml"], p.strip("{}")) for p in (MISSING, NOT_UTF8, CORRUPT_YAML, FOLDER)]
    add((["model", "import", AFILE, "--out", "plain.txt"], ".yaml"))
    c += [(["model", "import", AFILE, "--out", out], want) for out, want in
          ((PROC + ".yaml", "/proc/anklerehab-none"), (UNDER_FILE + ".yaml", "afile"))]
    add((["model", "import", AFILE, "--out", "s.yaml", "--knee", "nan"], "--knee"))
    add((["model", "import", AFILE, "--out", "s.yaml", "--side", "up"], "--side"))
    add((["lengths", "--ankle", "0", "--subtalar", "0", "--model", "nosuch.osim"], "nosuch.osim"))
    return c


def _command_of(argv: list[str]) -> str:
    words = [a for a in argv if not a.startswith("-") and "{" not in a]
    if not words:
        return "anklerehab"
    first = words[0]
    if first in ("model", "attachments", "robot", "key") and len(words) > 1:
        return f"{first} {words[1]}"
    return first


class _Servers:
    """TCP servers on 127.0.0.1 that are not Dask: one accepts and says nothing, one sends garbage;
    and a port nothing listens on."""

    def __init__(self) -> None:
        self.sockets, self.conns, self.ports = [], [], {}
        for name in ("silent", "garbage"):
            s = socket.socket()
            s.bind(("127.0.0.1", 0))
            s.listen(8)
            self.sockets.append(s)
            self.ports[name] = s.getsockname()[1]
            threading.Thread(target=self._serve, args=(s, name == "garbage"), daemon=True).start()
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.ports["closed"] = s.getsockname()[1]

    def _serve(self, s, garbage: bool) -> None:
        while True:
            try:
                conn, _ = s.accept()
            except OSError:
                return
            self.conns.append(conn)
            if garbage:
                with contextlib.suppress(OSError):
                    conn.sendall(b"HTTP/1.0 200 OK\r\n\r\n" + bytes(range(256)) * 8)

    def close(self) -> None:
        for s in self.sockets + self.conns:
            with contextlib.suppress(OSError):
                s.close()


def _make_inputs(folder: Path) -> dict:
    folder.mkdir(parents=True, exist_ok=True)
    paths = {"not_utf8": folder / "not_utf8.yaml", "corrupt_yaml": folder / "corrupt_yaml.yaml",
             "corrupt_json": folder / "corrupt_json.json", "empty": folder / "empty.yaml",
             "list_yaml": folder / "list_yaml.yaml", "afile": folder / "afile", "folder": folder / "folder",
             "missing": folder / "missing.yaml", "new": folder / "new"}
    paths["not_utf8"].write_bytes(b"knee_deg: \xff\xfe\x00 90\n")
    paths["corrupt_yaml"].write_text("a: [1, 2\n  b: {\n")
    paths["corrupt_json"].write_text('{"schema": "anklerehab.plan", "version": 1, "trajectory": {"time_s": [0, 0.')
    paths["empty"].write_text("")
    paths["list_yaml"].write_text("- 1\n- 2\n")
    paths["afile"].write_text("a regular file\n")
    paths["folder"].mkdir(exist_ok=True)
    from plans.signing import create_key

    paths["key"] = create_key(folder / "station.key", force=True).path   # a valid station key
    return paths


def _snapshot(root: Path) -> set:
    return {(str(p.relative_to(root)), p.stat().st_size, p.stat().st_mtime_ns)
            for p in root.rglob("*")} if root.exists() else set()


def _substitute(argv: list[str], paths: dict, servers: _Servers) -> list[str]:
    values = {k: str(v) for k, v in paths.items()}
    values.update({k: f"tcp://127.0.0.1:{p}" for k, p in servers.ports.items()})
    return [a.format(**values) for a in argv]


def _invoke(argv: list[str]) -> tuple[int | None, str, str, BaseException | None]:
    from anklerehab.cli import main

    out, err = io.StringIO(), io.StringIO()
    code, exc = 0, None
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            main(argv)
        except SystemExit as e:
            code = e.code if isinstance(e.code, int) else 1
        except BaseException as e:  # noqa: BLE001 - a traceback is what the table counts
            import traceback

            code, exc = 1, e
            err.write("Traceback (most recent call last):\n" + "".join(traceback.format_exception(e)))
    return code, out.getvalue(), err.getvalue(), exc


def run_case(argv_template: list[str], want: str, paths: dict, servers: _Servers) -> dict:
    argv = _substitute(argv_template, paths, servers)
    root = paths["afile"].parent
    before = _snapshot(root)
    box: dict = {}
    worker = threading.Thread(target=lambda: box.update(zip(("code", "out", "err", "exc"), _invoke(argv))), daemon=True)
    worker.start()
    worker.join(HANG_GUARD_S)
    hang = worker.is_alive()
    after = _snapshot(root) if not hang else before
    err = box.get("err", "")
    lines = [line for line in err.splitlines() if line.strip()]
    error_lines = [line for line in lines if not line.startswith("anklerehab: ")]   # notices may precede
    line = error_lines[0] if error_lines else ""
    result = {
        "command": _command_of(argv_template),
        "argv": argv_template, "want": want, "error_line": line, "code": box.get("code"), "hang": hang,
        "traceback": "Traceback" in err, "created": sorted(p for p, *_ in after - before),
        "one_line": len(error_lines) == 1 and line.startswith("error: "),
        "names_it": want.lower() in line.lower(),
    }
    result["ok"] = (not hang and result["code"] == 2 and result["one_line"] and not result["traceback"]
                    and not result["created"] and result["names_it"])
    return result


def run_all(workdir: Path) -> list[dict]:
    paths = _make_inputs(workdir / "inputs")
    servers = _Servers()
    cwd = os.getcwd()
    os.chdir(workdir / "inputs")   # a default output folder (robot simulate) would land here, and be seen
    try:
        return [run_case(argv, want, paths, servers) for argv, want in cases()]
    finally:
        os.chdir(cwd)
        servers.close()


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def table(results: list[dict]) -> str:
    n = len(results)
    tb = sum(r["traceback"] for r in results)
    hangs = sum(r["hang"] for r in results)
    partial = sum(bool(r["created"]) for r in results)
    ok = sum(r["code"] == 2 and r["one_line"] for r in results)
    commands = sorted({r["command"] for r in results})
    lines = [
        "# Malformed inputs: every command refuses them before any work",
        "",
        "Generated by `tests/test_malformed_inputs.py` (`python tests/test_malformed_inputs.py` rewrites this "
        "file; the test fails when it is not current). Each command line runs in-process through "
        "`anklerehab.cli.main`; `{not_utf8}`, `{corrupt_yaml}`, `{corrupt_json}`, `{empty}`, `{list_yaml}`, "
        "`{missing}`, `{folder}`, `{afile}` are a file with invalid UTF-8 bytes, corrupt YAML, truncated JSON, an "
        "empty file, a YAML list, a missing path, a folder and a regular file; `{new}` a folder that does not exist "
        "yet; `{silent}`/`{garbage}` TCP servers on 127.0.0.1 that accept and say nothing / send bytes that are not "
        "Dask's protocol, `{closed}` a port nothing listens on. A case passes when the exit status is 2, stderr has "
        "exactly one line `error: ...` (besides notices) containing the text in the *names* column, there is no "
        "traceback, it finishes, and no file or folder was created.",
        "",
        f"**Summary: {n} cases over {len(commands)} commands, {tb} tracebacks, {hangs} hangs, {partial} partial "
        f"outputs, {100.0 * ok / n:.0f} % exit 2 with one line.**",
        "",
        "| # | command line | names | error line (stderr) | result |",
        "|---|---|---|---|---|",
    ]
    for i, r in enumerate(results, 1):
        cmd = "anklerehab " + " ".join(a if a and " " not in a else repr(a) for a in r["argv"])
        status = "ok" if r["ok"] else ("HANG" if r["hang"] else f"FAIL (exit {r['code']}"
                                       + (", traceback" if r["traceback"] else "")
                                       + (f", created {r['created']}" if r["created"] else "") + ")")
        lines.append(f"| {i} | `{_cell(cmd)}` | `{_cell(r['want'])}` | {_cell(_stable(r['error_line']))} | {status} |")
    return "\n".join(lines) + "\n"


def _stable(line: str) -> str:
    """The error line without the run's temporary folder and port numbers (so the table is reproducible)."""
    import re

    line = re.sub(r"/\S*?/inputs/(\w+)", r"{\1}", line)
    line = re.sub(r"/\S*?/inputs\b", "{inputs}", line)
    line = re.sub(r"127\.0\.0\.1:\d+", "127.0.0.1:PORT", line)
    line = re.sub(r"\(byte \d+: ", "(byte N: ", line)
    return line


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    return run_all(tmp_path_factory.mktemp("malformed"))


def test_at_least_150_cases_across_every_command(results):
    from anklerehab.cli import main_group

    assert len(results) >= 150
    covered = {r["command"] for r in results}
    every = set()
    for name, cmd in main_group.commands.items():
        subs = getattr(cmd, "commands", None)
        every |= {f"{name} {s}" for s in subs} if subs else {name}
    assert every <= covered, f"commands without a malformed case: {sorted(every - covered)}"


def test_every_case_is_refused_cleanly(results):
    bad = [(r["argv"], r["code"], r["error_line"] or "(no error line)", r["created"], r["hang"], r["want"])
           for r in results if not r["ok"]]
    assert not bad, "\n".join(map(str, bad))


def test_the_committed_table_is_current(results):
    assert TABLE.exists(), "docs/malformed_inputs.md missing: python tests/test_malformed_inputs.py"
    def rows(text):
        """The summary and each row's command line, names and result: the error lines' wording may change
        with the loaders' messages without making the table stale."""
        summary = [line for line in text.splitlines() if line.startswith("**Summary")]
        cells = [line.split(" | ") for line in text.splitlines() if line.startswith("| ") and line[2].isdigit()]
        return summary, [(c[0], c[1], c[2], c[-1]) for c in cells]

    assert rows(TABLE.read_text(encoding="utf-8")) == rows(table(results)), \
        "docs/malformed_inputs.md is not current: python tests/test_malformed_inputs.py"


def test_a_run_that_fails_midway_leaves_no_result_folder(tmp_path, monkeypatch):
    """A command that fails after it made its output folder removes it (and the parents it made); a
    folder that existed before is kept."""
    from anklerehab.commands import sensitivity as cmd
    from test_sensitivity_fixtures import power_problem

    def half_then_fail(problem, out_dir, *args, **kwargs):
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        (Path(out_dir) / "gradient_matrix_pose0.csv").write_text("half")
        raise MemoryError("simulated failure mid-way")

    monkeypatch.setattr(cmd, "load_problem", lambda *a, **k: power_problem())
    monkeypatch.setattr(cmd.report, "run_report", half_then_fail)
    from anklerehab.cli import main

    with pytest.raises(MemoryError):
        main(["sensitivity", "--out", str(tmp_path / "new" / "sens"), "--no-progress"])
    assert not (tmp_path / "new").exists()
    (tmp_path / "kept").mkdir()
    (tmp_path / "kept" / "earlier.txt").write_text("an earlier run's file")
    with pytest.raises(MemoryError):
        main(["sensitivity", "--out", str(tmp_path / "kept"), "--no-progress"])
    assert (tmp_path / "kept" / "earlier.txt").read_text() == "an earlier run's file"


if __name__ == "__main__":
    import tempfile

    os.environ.setdefault("MPLBACKEND", "Agg")
    with tempfile.TemporaryDirectory() as tmp:
        res = run_all(Path(tmp))
    TABLE.write_text(table(res), encoding="utf-8")
    failed = [r for r in res if not r["ok"]]
    print(f"wrote {TABLE}: {len(res)} cases, {len(failed)} failing")
    for r in failed:
        print("FAIL", r["argv"], r["code"], r["error_line"], r["created"], file=sys.stderr)
    sys.exit(1 if failed else 0)
