"""One source per truth: each check fails when a second definition appears where
it can be seen (the Python tree's AST, the C sources, the READMEs), and says
where the one source is.

- status bits and ORVS_ST_INVALID_MASK: orvs_fw/core/include/orvs/status.h ->
  orvs.status (through the core binding); the dialect XML's enum mirrors it;
- ADC channel map: hardware/frontend.toml [adc_channels] map -> orvs_board.h
  (stage.c) and orvs.channels;
- board file: read by orvs.config.load_frontend only (the firmware generator
  reads it standalone at build time), located by orvs.resources;
- quaternion -> DCM: orvs.geometry.quat_to_dcm;
- host-port binary: orvs.resources.host_binary(), environment ORVS_HOST only;
- stage gain ratio: derived by orvs_fw/core/gen_board_header.py, never typed;
- beacon measurement model: orvs_sim/beacon.py, FOV from the board file;
- atomic file writes: orvs.atomic.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from functools import cache
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent
STATUS_H = REPO / "orvs_fw" / "core" / "include" / "orvs" / "status.h"
DIALECT_XML = REPO / "orvs_fw" / "protocol" / "orvs.xml"
BOARD = REPO / "hardware" / "frontend.toml"
GEN = REPO / "orvs_fw" / "core" / "gen_board_header.py"
SKIP_DIRS = {".venv", "build", "_generated", ".git", "__pycache__", "out", "orvs.egg-info"}
THIS = Path(__file__).resolve()


def _files(*suffixes: str) -> Iterator[Path]:
    for p in sorted(REPO.rglob("*")):
        rel = p.relative_to(REPO)
        if any(part in SKIP_DIRS for part in rel.parts) or not p.is_file():
            continue
        if p.suffix in suffixes and p.resolve() != THIS:
            yield p


@cache
def _trees() -> list[tuple[str, ast.Module, str]]:
    out = []
    for p in _files(".py"):
        text = p.read_text(encoding="utf-8")
        out.append((str(p.relative_to(REPO)), ast.parse(text, str(p)), text))
    return out


def _parents(tree: ast.AST) -> dict[ast.AST, ast.AST]:
    return {c: n for n in ast.walk(tree) for c in ast.iter_child_nodes(n)}


def _stmt_of(node: ast.AST, parents: dict[ast.AST, ast.AST]) -> ast.AST:
    while not isinstance(node, ast.stmt) and node in parents:
        node = parents[node]
    return node


def _int(node: ast.AST) -> int | None:
    """The value of an int literal (also ~literal, -literal); None otherwise."""
    if isinstance(node, ast.Constant) and type(node.value) is int:
        return node.value
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Invert | ast.USub):
        v = _int(node.operand)
        return None if v is None else (~v if isinstance(node.op, ast.Invert) else -v)
    return None


def _const_bits(node: ast.AST) -> int | None:
    """The value of an expression of int literals under | & << ~ (e.g. 4 | 8, 1 << 5)."""
    v = _int(node)
    if v is not None or not isinstance(node, ast.BinOp):
        return v
    a, b = _const_bits(node.left), _const_bits(node.right)
    if a is None or b is None:
        return None
    ops = {ast.BitOr: a | b, ast.BitAnd: a & b, ast.LShift: a << b if 0 <= b < 64 else 0}
    return ops.get(type(node.op))


# ---------------------------------------------------------------- status bits


def _header_status() -> tuple[dict[str, int], list[str]]:
    text = STATUS_H.read_text()
    bits = {m[1]: 1 << int(m[2]) for m in re.finditer(r"ORVS_ST_(\w+)\s*=\s*1u\s*<<\s*(\d+)", text)}
    m = re.search(r"#define\s+ORVS_ST_INVALID_MASK\s*\(((?:[^()\\]|\\\n)*)\)", text)
    assert m, f"{STATUS_H}: no ORVS_ST_INVALID_MASK (...) definition"
    return bits, re.findall(r"ORVS_ST_(\w+)", m[1])


def test_status_bits_header_xml_and_python_agree() -> None:
    from orvs import status

    bits, invalid = _header_status()
    assert len(bits) >= 10 and set(invalid) <= set(bits), (bits, invalid)
    root = ET.parse(DIALECT_XML).getroot()
    enum = root.find(".//enum[@name='ORVS_STATUS_FLAGS']")
    assert enum is not None, f"{DIALECT_XML}: no enum ORVS_STATUS_FLAGS"
    xml = {
        e.get("name", "").removeprefix("ORVS_ST_"): int(e.get("value", "-1"))
        for e in enum.iter("entry")
    }
    assert xml == bits, (
        f"{DIALECT_XML} enum ORVS_STATUS_FLAGS differs from {STATUS_H} (the one source): "
        f"{xml} != {bits}"
    )
    assert status.bits() == bits, (
        "orvs.status (the core binding) differs from status.h: declare every ORVS_ST_* "
        "in orvs/dsp_build.py's CDEF and rebuild (make host)"
    )
    mask = 0
    for name in invalid:
        mask |= bits[name]
    assert status.invalid_mask() == mask == 0x19F
    assert status.names(status.invalid_mask()) == invalid
    assert not mask & (bits["UNCALIBRATED"] | bits["CLOCK_FALLBACK"])


def test_no_second_status_definition_in_python() -> None:
    """No status literal: an int equal to the mask, an int literal and-ed/or-ed
    with something named status, or a name like INVALID_MASK / ST_SAT_X bound to
    literals outside orvs/status.py."""
    from orvs import status

    mask = status.invalid_mask()
    bad = []
    for rel, tree, _ in _trees():
        if rel == "orvs/status.py":
            continue
        for node in ast.walk(tree):
            if _int(node) == mask and not isinstance(getattr(node, "operand", None), ast.UnaryOp):
                bad.append(f"{rel}:{node.lineno}: literal {mask:#x} (the invalid mask)")
            pairs: list[tuple[ast.AST, ast.AST]] = []
            if isinstance(node, ast.BinOp) and isinstance(node.op, ast.BitAnd | ast.BitOr):
                pairs = [(node.left, node.right), (node.right, node.left)]
            elif isinstance(node, ast.AugAssign) and isinstance(node.op, ast.BitAnd | ast.BitOr):
                pairs = [(node.target, node.value)]
            for word, lit in pairs:
                v = _const_bits(lit)
                if v and re.search(r"status", ast.unparse(word), re.IGNORECASE):
                    bad.append(
                        f"{rel}:{node.lineno}: status bits as a literal ({ast.unparse(node)})"
                    )
            if isinstance(node, ast.Assign | ast.AnnAssign):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                for t in targets:
                    for n in ast.walk(t):
                        name = n.id if isinstance(n, ast.Name) else ""
                        if re.fullmatch(r"(ORVS_)?ST_[A-Z_]+|INVALID(_MASK)?", name) and any(
                            _int(c) is not None for c in ast.walk(node.value or t)
                        ):
                            bad.append(f"{rel}:{node.lineno}: {name} restated")
            if isinstance(node, ast.FunctionDef) and node.name.lstrip("_") == "invalid_mask":
                bad.append(f"{rel}:{node.lineno}: a second invalid_mask()")
    assert not bad, "status bits have one source, status.h via orvs.status:\n" + "\n".join(bad)


def test_no_status_literal_in_c() -> None:
    bad = [
        f"{p.relative_to(REPO)}:{i}: {line.strip()}"
        for p in _files(".c", ".h")
        for i, line in enumerate(p.read_text(errors="replace").splitlines(), 1)
        if re.search(r"\b(0x19[fF]|415u?)\b", line)
    ]
    assert not bad, "ORVS_ST_INVALID_MASK lives in core/include/orvs/status.h:\n" + "\n".join(bad)


# ---------------------------------------------------------------- channel map


def _header_map(tmp_path: Path) -> tuple[int, list[list[list[int]]]]:
    out = tmp_path / "orvs_board.h"
    subprocess.run([sys.executable, str(GEN), str(BOARD), str(out)], check=True)
    text = out.read_text()
    n = int(re.search(r"ORVS_BOARD_ADC_NUM_CHANNELS (\d+)u", text)[1])  # type: ignore[index]
    init = re.search(r"ORVS_BOARD_ADC_CHANNEL_MAP (\{.*\})", text)[1]  # type: ignore[index]
    return n, ast.literal_eval(init.replace("{", "[").replace("}", "]").replace("u", ""))


def test_channel_map_board_header_python_and_core_agree(tmp_path: Path) -> None:
    from orvs import dsp
    from orvs.channels import channel_map

    cm = channel_map()
    n, table = _header_map(tmp_path)
    assert n == cm.n == 8
    for axis in (0, 1):
        for si, stage in enumerate((3, 2)):
            assert tuple(table[axis][si]) == cm.pair(axis, stage), (axis, stage)
    # the thesis's map (REFERENCE.md): 1/2 X stage 3, 3/4 Y stage 3, 5/6 X stage 2, 7/8 Y stage 2
    assert [cm.pair(a, s) for s in (3, 2) for a in (0, 1)] == [(1, 2), (3, 4), (5, 6), (7, 8)]
    # The C plan asks for the map's inputs: stage 3 first; X clipped -> X at stage 2.
    core = dsp.Core(dsp.CoreConfig.default().replace(plan=dsp.Plan.SIMULTANEOUS))
    asked: list[set[int]] = []
    x3 = set(cm.pair(0, 3))

    def clip_x3(ch: np.ndarray, t: np.ndarray) -> np.ndarray:
        asked[-1].update(int(c) for c in ch)
        return np.where(np.isin(ch, list(x3)), 0, 32768).astype(np.uint16)

    t0 = 10**9
    for _ in range(2):
        asked.append(set())
        core.acquire(clip_x3, t0)
        t0 = core.frame_end_ns
    assert asked[0] == x3 | set(cm.pair(1, 3))
    assert asked[1] == set(cm.pair(0, 2)) | set(cm.pair(1, 3))


def test_stage_c_uses_the_generated_map() -> None:
    src = (REPO / "orvs_fw" / "core" / "src" / "stage.c").read_text()
    body = src[src.index("uint8_t orvs_stage_channel(") :].split("\n}\n", 1)[0]
    assert "ORVS_BOARD_ADC_CHANNEL_MAP" in src and not re.search(r"\b[3-8]u\b", body), (
        "stage.c's orvs_stage_channel must read ORVS_BOARD_ADC_CHANNEL_MAP "
        "(hardware/frontend.toml [adc_channels] map), not restate channel numbers"
    )


def _channel_patterns() -> tuple[list[list[int]], list[set[int]]]:
    from orvs.channels import channel_map

    cm = channel_map()
    row = (cm.stage == 3).astype(int)
    seqs = [list(a) for a in (cm.electrode, row, cm.axis, cm.which, cm.stage)]
    seqs += [s[1:] for s in seqs]
    sets = [
        {c.adc for c in cm.channels if getattr(c, k) == v}
        for k, vals in (("stage", (2, 3)), ("axis", (0, 1)), ("which", (0, 1)))
        for v in vals
    ]
    return seqs, sets


def _flat_ints(node: ast.AST) -> list[int] | None:
    if isinstance(node, ast.List | ast.Tuple | ast.Set):
        out: list[int] = []
        for e in node.elts:
            v = _int(e)
            sub = [v] if v is not None else _flat_ints(e)
            if sub is None:
                return None
            out += sub
        return out
    return None


# Packages that model the hardware (tests and fuzz seeds may spell channels out:
# they are data that exercise the map, and break when it changes).
MODEL_PACKAGES = ("orvs/", "link_budget/", "orvs_sim/", "orvs_ahrs/", "orvs_cal/", "orvs_validate/")


def test_no_channel_map_literal_in_python() -> None:
    """No literal list of channel numbers (per-channel electrode/stage tables,
    the channels of a stage/axis/electrode) and no `ch <= 4`-style split."""
    seqs, sets = _channel_patterns()
    ctx = re.compile(r"\bch\b|\bchs?_|chan|pair|stage|electrode|\bcm\b", re.IGNORECASE)
    bad = []
    for rel, tree, _ in _trees():
        if rel == "orvs/channels.py" or not rel.startswith(MODEL_PACKAGES):
            continue
        parents = _parents(tree)
        for node in ast.walk(tree):
            flat = _flat_ints(node)
            if (
                flat is not None
                and len(flat) >= 4
                and not isinstance(parents.get(node), ast.List | ast.Tuple)
            ):
                stmt = ast.unparse(_stmt_of(node, parents))
                if flat in seqs or (
                    ctx.search(stmt) and (set(flat) in sets or sorted(flat) == list(range(1, 9)))
                ):
                    bad.append(f"{rel}:{node.lineno}: {ast.unparse(node)}")
            if (
                isinstance(node, ast.Dict)
                and sum(1 <= (_int(k) or 0) <= 8 for k in node.keys if k) >= 4
            ):
                stmt = ast.unparse(_stmt_of(node, parents))
                if ctx.search(stmt):
                    bad.append(f"{rel}:{node.lineno}: a channel-number dict")
            if (
                isinstance(node, ast.Compare)
                and re.fullmatch(r"ch|chan(nel)?s?", ast.unparse(node.left))
                and any(_int(c) in (4, 5) for c in node.comparators)
            ):
                bad.append(f"{rel}:{node.lineno}: {ast.unparse(node)} (a stage split by number)")
    assert not bad, (
        "the ADC channel map lives in hardware/frontend.toml [adc_channels] "
        "(orvs.channels.channel_map(), FrontEnd.channels):\n" + "\n".join(bad)
    )


# ----------------------------------------------------- board file, DCM, host


def test_one_reader_of_the_board_file() -> None:
    """tomllib reads of the board file only in orvs/config.py (and the firmware's
    standalone generator); every other load_frontend builds on it; the file is
    located by orvs.resources only."""
    readers = {"orvs/config.py", "orvs_fw/core/gen_board_header.py"}
    locators = {"orvs/resources.py", "orvs/dsp_build.py"}  # dsp_build: the build, from the source
    bad = []
    for rel, tree, _ in _trees():
        if rel.startswith("tests/"):
            continue
        parents = _parents(tree)
        uses_toml = any(
            isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name) and n.value.id == "tomllib"
            and n.attr in ("load", "loads")
            for n in ast.walk(tree)
        )  # fmt: skip
        board_names = {
            n.id if isinstance(n, ast.Name) else n.attr
            for n in ast.walk(tree)
            if isinstance(n, ast.Name | ast.Attribute)
        } & {"FRONTEND_TOML", "board_file", "DEFAULT_PATH"}
        if uses_toml and rel not in readers and board_names:
            bad.append(f"{rel}: reads a board file with tomllib ({', '.join(sorted(board_names))})")
        for n in ast.walk(tree):
            if isinstance(n, ast.FunctionDef) and n.name == "load_frontend" and rel not in readers:
                calls = {ast.unparse(c.func) for c in ast.walk(n) if isinstance(c, ast.Call)}
                if "config.load_frontend" not in calls:
                    bad.append(f"{rel}:{n.lineno}: load_frontend() not built on orvs.config's")
            if isinstance(n, ast.Constant) and n.value == "frontend.toml" and rel not in locators:
                up = parents.get(n)
                joined = isinstance(up, ast.BinOp) and isinstance(up.op, ast.Div)
                called = isinstance(up, ast.Call) and re.search(
                    r"joinpath|Path|data_file|files", ast.unparse(up.func)
                )
                if joined or called:
                    bad.append(f"{rel}:{n.lineno}: locates frontend.toml itself")
    assert not bad, (
        "the board file has one reader, orvs.config.load_frontend (located by "
        "orvs.resources.board_file):\n" + "\n".join(bad)
    )


def test_one_quaternion_to_dcm() -> None:
    bad = [
        f"{rel}:{n.lineno}: def {n.name}"
        for rel, tree, _ in _trees()
        if rel != "orvs/geometry.py"
        for n in ast.walk(tree)
        if isinstance(n, ast.FunctionDef)
        and not n.name.startswith("test_")
        and re.search(r"dcm|quat2(rot|mat)|rot(ation)?_from_quat", n.name, re.IGNORECASE)
    ]
    assert not bad, "quaternion -> DCM is orvs.geometry.quat_to_dcm:\n" + "\n".join(bad)


def test_one_host_binary_variable() -> None:
    bad = [
        str(p.relative_to(REPO))
        for p in _files(".py", ".md", ".c", ".h", ".sh", ".txt", ".toml", ".cmake")
        if "ORVS_HOST_BIN" in p.read_text(errors="replace")
    ]
    mk = (REPO / "Makefile").read_text()
    bad += ["Makefile"] if "ORVS_HOST_BIN" in mk else []
    assert not bad, "the host binary is orvs.resources.host_binary() (env ORVS_HOST): " + ", ".join(
        bad
    )


# --------------------------------------------------------- stage gain ratio


def test_stage_gain_ratio_is_not_typed() -> None:
    pat = re.compile(r"gain[ _]ratio[^\n]{0,40}?\b(4\d(\.\d+)?)\b", re.IGNORECASE)
    bad = [
        f"{p.relative_to(REPO)}:{i}: {line.strip()}"
        for p in _files(".c", ".h", ".md")
        if p.name != "CHANGELOG.md"
        for i, line in enumerate(p.read_text(errors="replace").splitlines(), 1)
        if pat.search(line)
    ]
    import tomllib

    fw = tomllib.loads(BOARD.read_text())["firmware"]
    if "stage_gain_ratio" in fw:
        bad.append(f"{BOARD}: firmware.stage_gain_ratio typed")
    assert not bad, (
        "the stage gain ratio is derived from [stage3] by orvs_fw/core/gen_board_header.py "
        "(ORVS_BOARD_STAGE_GAIN_RATIO); say where it comes from, do not type it:\n" + "\n".join(bad)
    )


# ------------------------------------------------------------ beacon model


def test_one_beacon_measurement_model() -> None:
    bad = []
    for rel, tree, _ in _trees():
        if rel == "orvs_sim/beacon.py" or rel.startswith("tests/"):
            continue
        sim = rel.startswith(("orvs_sim/", "orvs_ahrs/"))
        for n in ast.walk(tree):
            if isinstance(n, ast.FunctionDef) and re.search(
                r"simulate_beacon|beacon_(measurement|model)", n.name
            ):
                bad.append(f"{rel}:{n.lineno}: def {n.name}")
            if not sim:
                continue
            # a field of view typed into a simulator (defaults, keywords, assignments)
            named: list[tuple[str, ast.AST]] = []
            if isinstance(n, ast.keyword) and n.arg:
                named.append((n.arg, n.value))
            if isinstance(n, ast.AnnAssign) and isinstance(n.target, ast.Name) and n.value:
                named.append((n.target.id, n.value))
            if isinstance(n, ast.Assign):
                named += [(t.id, n.value) for t in n.targets if isinstance(t, ast.Name)]
            if isinstance(n, ast.arguments):
                args = n.posonlyargs + n.args
                named += list(
                    zip(
                        [a.arg for a in args[len(args) - len(n.defaults) :]],
                        n.defaults,
                        strict=True,
                    )
                )
                named += [(a.arg, d) for a, d in zip(n.kwonlyargs, n.kw_defaults, strict=True) if d]
            for name, value in named:
                if (
                    "fov" in name.lower()
                    and isinstance(value, ast.Constant)
                    and isinstance(value.value, float | int)
                ):
                    bad.append(f"{rel}:{getattr(value, 'lineno', 0)}: {name} = {value.value} typed")
    assert not bad, (
        "the beacon measurement model is orvs_sim/beacon.py (FOV: board "
        "optics.fov_half_housing_deg, sigma: the link budget):\n" + "\n".join(bad)
    )


def test_beacon_model_follows_the_board_and_link_budget() -> None:
    """The one model's FOV edge and sigma move with the board file (bounds from
    both sides): in view just inside optics.fov_half_housing_deg, out just
    outside; sigma equals the link budget's and scales as range^2."""
    import math

    from link_budget import analytic
    from link_budget.frontend import load_frontend
    from orvs import status
    from orvs_sim import beacon

    fe = load_frontend()
    lim = math.radians(fe.optics.fov_half_housing_deg)
    assert math.isclose(beacon.fov_half_rad(fe), lim)
    a = np.array([lim - 1e-4, lim + 1e-4, 0.0, 0.0])
    m = beacon.measure(a, np.zeros(4), np.full(4, 50.0), np.array([1, 1, 1, -1]), noise=False)
    assert m.in_view.tolist() == [True, False, True, False]
    dark = status.bit("NO_SIGNAL_X") | status.bit("NO_SIGNAL_Y")
    assert m.status.tolist() == [0, dark, 0, dark]
    pd = analytic.power_density(fe.beacons["A"], 50.0)
    assert math.isclose(m.sigma_x[2], float(analytic.angle_sigma_rad(fe, pd, 0.0)), rel_tol=1e-12)
    m2 = beacon.measure([0.0], [0.0], [100.0], [1.0], noise=False)
    assert math.isclose(m2.sigma_x[0] / m.sigma_x[2], 4.0, rel_tol=1e-9)
    narrow = fe.replace(**{"optics.fov_half_housing_deg": 6.0})
    m3 = beacon.measure([math.radians(8.0)], [0.0], [50.0], [1.0], frontend=narrow)
    assert not m3.in_view[0]
    # noise: drawn with the stated sigma (400 draws: within 15 % either side)
    k = 400
    m4 = beacon.measure(np.zeros(k), np.zeros(k), np.full(k, 50.0), np.ones(k), seed=3)
    ratio = float(np.std(m4.angle_x) / m4.sigma_x[0])
    assert 0.85 < ratio < 1.15, ratio
    with pytest.raises(ValueError):
        beacon.measure([0.0], [0.0], [50.0], [1.0], sigma_floor_rad=-1.0)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda m: m[1].update(adc=1), "adc 1 appears twice"),
        (lambda m: m[7].update(stage=3), "already on adc"),
        (lambda m: m[0].update(electrode="Z1"), "electrode: expected one of"),
        (lambda m: m[0].update(adc=9), "adc: expected an input number 1..8"),
        (lambda m: m.pop(), "no input for Y2 stage 2"),
    ],
)
def test_a_bad_channel_map_is_refused_by_both_readers(tmp_path: Path, edit, message) -> None:  # type: ignore[no-untyped-def]
    """The generator (exit 2, one line) and orvs.channels (OrvsError) refuse the
    same bad maps, naming the key."""
    import tomllib

    from orvs.channels import from_doc
    from orvs.errors import OrvsError

    doc = tomllib.loads(BOARD.read_text())
    m = doc["adc_channels"]["map"]
    edit(m)
    with pytest.raises(OrvsError, match=r"adc_channels\.map") as exc:
        from_doc(doc, "board")
    assert message in str(exc.value)
    lines = [
        "[[adc_channels.map]]\n" + "".join(f"{k} = {v!r}\n".replace("'", '"') for k, v in e.items())
        for e in m
    ]
    text = re.sub(r"(?ms)^\[adc_channels\]\n.*?^source = .*?\n", "", BOARD.read_text())
    src = tmp_path / "frontend.toml"
    src.write_text(text + "\n" + "\n".join(lines))
    r = subprocess.run(
        [sys.executable, str(GEN), str(src), str(tmp_path / "b.h")], capture_output=True, text=True
    )
    assert r.returncode == 2 and message in r.stderr and r.stderr.count("\n") == 1, r.stderr
    assert not (tmp_path / "b.h").exists()


def test_one_gravity_constant() -> None:
    """Standard gravity lives in orvs/geometry.py (GRAVITY_M_S2); the tests
    may spell it as an independent oracle."""
    found = []
    for rel, tree, _ in _trees():
        if rel == "orvs/geometry.py" or rel.startswith("tests/"):
            continue
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and node.value in (9.80665, 9.81, 9.8):
                found.append(f"{rel}:{node.lineno}")
    assert found == [], "gravity typed again; use orvs.geometry.GRAVITY_M_S2"


# os.replace elsewhere is not a file write: a growing recording's final rename
# (monitor), the binding's build step (runs before the package exists), a pty's
# symlink, rerun's own recording; the firmware's build scripts (orvs_fw/) run
# standalone under CMake, without the package
ATOMIC_EXEMPT = {
    "orvs/atomic.py", "orvs/fwtool/monitor.py", "orvs/dsp_build.py",
    "orvs_sim/cnc/ptyport.py", "orvs_validate/replay.py",
}  # fmt: skip


def test_one_atomic_write() -> None:
    """Temp file + rename is written once, in orvs.atomic."""
    bad = [
        f"{rel}:{n.lineno}"
        for rel, tree, _ in _trees()
        if rel not in ATOMIC_EXEMPT and not rel.startswith(("tests/", "orvs_fw/"))
        for n in ast.walk(tree)
        if isinstance(n, ast.Call)
        and isinstance(n.func, ast.Attribute)
        and (
            (n.func.attr == "replace" and isinstance(n.func.value, ast.Name)
             and n.func.value.id == "os")
            or (n.func.attr in ("replace", "rename") and isinstance(n.func.value, ast.Name)
                and "tmp" in n.func.value.id)
        )
    ]  # fmt: skip
    assert not bad, "atomic writes are orvs.atomic (replacing, write_*):\n" + "\n".join(bad)
