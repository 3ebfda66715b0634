"""The generated dialect: the C core and the XML agree, both Python modules decode
their messages, connections read files with our dialect."""

from __future__ import annotations

import os
import re
from collections import Counter
from pathlib import Path

import pytest

from orvs import protocol
from orvs.errors import OrvsError

REPO = Path(__file__).resolve().parents[2]
INCLUDE = REPO / "orvs_fw" / "core" / "include" / "orvs"


def _c_enum(text: str, prefix: str) -> dict[str, int]:
    out = {}
    for name, expr in re.findall(rf"\b({prefix}\w+)\s*=\s*([^,}}/\n]+)", text):
        expr = expr.strip().rstrip(",").replace("u", "")
        out[name] = int(eval(expr, {}))  # "1 << 3" style constants only
    return out


def test_status_bits_and_plans_agree_with_the_core_headers() -> None:
    """app.h skips mavgen's copies of these enums in favour of the core's, so the
    values must be the same."""
    mav = protocol.mavlink()
    status = _c_enum((INCLUDE / "status.h").read_text(), "ORVS_ST_")
    assert len(status) == 12  # 10 + the several-beacon bits (dialect 2)
    for name, value in status.items():
        assert getattr(mav, name) == value, name
    cfg = (INCLUDE / "config.h").read_text()
    plans = _c_enum(cfg, "ORVS_PLAN_")
    assert plans["ORVS_PLAN_THESIS"] == mav.ORVS_PLAN_THESIS == 0
    assert plans["ORVS_PLAN_SIMULTANEOUS"] == mav.ORVS_PLAN_SIMULTANEOUS == 1
    est = _c_enum(cfg, "ORVS_EST_")
    assert est["ORVS_EST_RECTIFIED"] == mav.ORVS_ESTIMATOR_RECTIFIED
    assert est["ORVS_EST_LOCKIN"] == mav.ORVS_ESTIMATOR_LOCKIN


def test_apm_module_reads_an_ardupilot_tlog_and_orvs_messages(logs_dir, tmp_path) -> None:
    conn = protocol.connection(str(logs_dir / "vtol.tlog"), apm=True)
    counts = Counter(m.get_type() for m in protocol.messages(conn))
    assert counts["AHRS2"] > 800 and counts["ATTITUDE"] > 800
    apm = protocol.encoder(apm=True)
    m = apm.orvs_measurement_encode(5, 1, 0, [1, 2, 3, 4], 0.1, 0.2, 0.01, 0.02, 9, 9, 0, 0,
                                    1000.0, 10.0, 188, 3, 3, 1, 1, 1)  # fmt: skip
    got = protocol.parse(m.pack(apm), apm=True)
    assert got[0].get_type() == protocol.MEASUREMENT and got[0].angle_y == pytest.approx(0.02)


def test_connection_on_a_raw_stream_file(run, synth, tmp_path) -> None:
    r = run(synth.stream(synth(10)))
    f = tmp_path / "out.mavlink"
    conn = protocol.connection(str(f))
    counts = Counter(m.get_type() for m in protocol.messages(conn))
    assert counts[protocol.MEASUREMENT] == 10 == len(r.of(protocol.MEASUREMENT))
    assert counts[protocol.STATUS] >= 1


def test_missing_generated_code_says_make_gen(monkeypatch) -> None:
    import importlib

    real = importlib.import_module

    def fake(name: str, *a, **k):
        if name.startswith("orvs._generated"):
            raise ModuleNotFoundError(name)
        return real(name, *a, **k)

    monkeypatch.setattr(importlib, "import_module", fake)
    with pytest.raises(OrvsError, match="make gen"):
        protocol.mavlink()


def test_app_has_no_writable_statics() -> None:
    """All app state lives in orvs_app_t: the library defines no data or bss symbol
    (mavgen's per-channel status/buffer arrays are not instantiated)."""
    import shutil
    import subprocess

    from orvs import resources

    lib = resources.build_dir("host") / "app" / "liborvs_app.a"
    lib = Path(os.environ.get("ORVS_APP_LIB", lib))
    if not lib.is_file():
        pytest.fail(f"{lib} not built: run `make host`")
    nm = shutil.which("nm")
    assert nm is not None
    out = subprocess.run([nm, str(lib)], capture_output=True, text=True, check=True).stdout
    writable = [ln for ln in out.splitlines() if re.search(r" [bBdD] ", ln)]
    # the sanitized clang build's own instrumentation data (UBSan source locations,
    # ASan globals' metadata) is not app state
    instrumentation = re.compile(r" (__unnamed_\d+|___asan_gen_\S*|__asan_\S*|__ubsan\S*)$")
    writable = [ln for ln in writable if not instrumentation.search(ln)]
    assert writable == []


def test_dialect_version_2_adds_beacon_id_as_an_extension(tmp_path) -> None:
    """Issue 14: ORVS_MEASUREMENT carries the beacon id (dialect version 2) as a
    MAVLink v2 extension field: a decoder generated from version 1 (no beacon_id)
    still reads every other field of a version-2 message, and the new decoder
    reads a version-1 message with beacon_id 0."""
    import importlib.util
    import shutil
    import subprocess

    from pymavlink.generator import mavgen

    xml = REPO / "orvs_fw" / "protocol" / "orvs.xml"
    text = xml.read_text()
    assert re.search(r"<version>2</version>", text)
    msg = text[text.index('name="ORVS_MEASUREMENT"') :]
    msg = msg[: msg.index("</message>")]
    assert msg.index("<extensions/>") < msg.index('name="beacon_id"')
    # version 1: this XML without the extension block
    v1 = re.sub(r"\s*<extensions/>\s*<field[^>]*name=\"beacon_id\"[^<]*</field>", "", text)
    v1 = v1.replace("<version>2</version>", "<version>1</version>")
    assert "beacon_id" not in v1
    xml_dir = tmp_path / "xml"
    xml_dir.mkdir()
    src = Path(mavgen.__file__).resolve().parents[1] / "dialects" / "v20"
    for f in src.glob("*.xml"):  # common.xml and what it includes, as generate.py does
        shutil.copy(f, xml_dir)
    (xml_dir / "orvs.xml").write_text(v1)
    out = tmp_path / "orvs_v1.py"
    subprocess.run(
        [
            os.sys.executable,
            "-m",
            "pymavlink.tools.mavgen",
            "--lang=Python3",
            "--wire-protocol=2.0",
            f"--output={out}",
            str(xml_dir / "orvs.xml"),
        ],
        check=True,
        capture_output=True,
    )
    spec = importlib.util.spec_from_file_location("orvs_v1", out)
    assert spec is not None and spec.loader is not None
    old = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(old)
    new = protocol.mavlink()
    args = (5, 1, 0, [1.0, 2.0, 3.0, 4.0], 0.1, 0.2, 0.01, 0.02, 9.0, 9.0, 0.0, 0.0,
            979.2, 10.6, 188, 3, 3, 1, 1, 1)  # fmt: skip
    enc_new = new.MAVLink(None, srcSystem=1, srcComponent=1)
    buf = enc_new.orvs_measurement_encode(*args, beacon_id=3).pack(enc_new)
    got_old = old.MAVLink(None).parse_buffer(bytes(buf))
    assert got_old and got_old[0].angle_y == pytest.approx(0.02) and got_old[0].windows == 1
    assert not hasattr(got_old[0], "beacon_id")
    got_new = new.MAVLink(None).parse_buffer(bytes(buf))
    assert got_new[0].beacon_id == 3
    enc_old = old.MAVLink(None, srcSystem=1, srcComponent=1)
    buf1 = enc_old.orvs_measurement_encode(*args).pack(enc_old)
    back = new.MAVLink(None).parse_buffer(bytes(buf1))
    assert back[0].beacon_id == 0 and back[0].freq_hz == pytest.approx(979.2)
