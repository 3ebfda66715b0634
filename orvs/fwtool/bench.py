"""`orvs fw bench`: what the firmware costs on the chip, per plan and estimator.

The cost is counted on the ARM code (:mod:`orvs.fwtool.armbench`): the core and
app of ``make arm`` (``orvs_core_bench.elf``) executed in the Unicorn engine,
every instruction counted, M4 cycles by a stated per-class model (loads,
FPU, branches taken or not, flash wait states with and without the ART
accelerator; :mod:`orvs.fwtool.armcount`). For each plan and estimator the
``results`` list has ``arm_instructions_per_measurement`` (inside
``orvs_frame_acquired`` and ``orvs_process_frame``), ``m4_cycles_per_measurement``, the same per loop
iteration, and ``rate_hz``, ``cpu_load_percent`` and ``slot_percent`` as the
image runs (its schedule and sampling driver: ``image_schedule``); ``cases``
adds an acquisition frame, a no-beacon frame and the thesis plan with both
axes saturated; ``worst_case_slot_percent`` is the worst of them all.

The X/Y skew and the valid fraction come from the release host port
(``make release``) on the same synthetic frames: the core's own plan through
the binding (``orvs.dsp.Core.acquire``) with a documented test signal
(:func:`test_signal`), so the sample times are the firmware's.
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from orvs import cliargs, resources
from orvs.channels import channel_map
from orvs.errors import OrvsError

MCU_HZ = 168e6
DEFAULT_CPI = 1.5
PLANS = {0: "thesis", 1: "simultaneous"}
ESTIMATORS = {0: "rectified", 1: "lockin"}

# Test signal (documented in test_signal)
SIGNAL_MID = 32768.0  # ADC mid-scale [counts]
SIGNAL_PAIR_AMP = 8000.0  # stage-3 square-wave amplitude of a pair's sum [counts]
SIGNAL_NOISE = 10.0  # white noise per sample [counts rms]
SIGNAL_PHASE = 0.3  # beacon phase at t = 0 [rad]
SIGNAL_FREQ_OFFSET = 0.01  # beacon runs 1 % fast (free-running)


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "bench",
        help="instructions per measurement (callgrind), M4 load, rate and X/Y skew per plan/estimator",
        description=__doc__,
        formatter_class=cliargs.RawHelpFormatter,
    )
    p.add_argument("--frames", type=cliargs.int_range(2), default=200, help="frames per run")
    p.add_argument(
        "--cpi",
        type=cliargs.positive_float(),
        default=DEFAULT_CPI,
        help="M4F cycles per host instruction",
    )
    p.add_argument(
        "--host",
        type=cliargs.existing_file,
        help="orvs_host to profile (default: the release build, make release)",
    )
    cliargs.add_json(p)
    cliargs.add_progress(p)
    p.set_defaults(func=run)


def test_signal(ch: np.ndarray, t_ns: np.ndarray, angle_x: float, angle_y: float,
                cfg: Any, rng: np.random.Generator) -> np.ndarray:  # fmt: skip
    """ADC counts of channel ch (1..8) at t_ns [ns]: a square-wave beacon at
    beacon_hz x (1 + SIGNAL_FREQ_OFFSET), phase SIGNAL_PHASE, on mid-scale 32768. Each
    pair's sum has SIGNAL_PAIR_AMP counts at stage 3 (stage 2: divided by the stage
    gain ratio) and splits by the nominal lens model, A1 = A (1 + u)/2, A2 = A (1 - u)/2
    with u = tan(angle) f / (L/2), so Xm = u; plus SIGNAL_NOISE counts rms."""
    ch = np.asarray(ch)
    t = np.asarray(t_ns, dtype=float) * 1e-9
    f_hz = float(cfg.beacon_hz) * (1.0 + SIGNAL_FREQ_OFFSET)
    sq = np.where(np.sin(2 * np.pi * f_hz * t + SIGNAL_PHASE) >= 0.0, 1.0, -1.0)
    k = float(cfg.focal_length_m) / float(cfg.detector_half_m)
    u = np.array([math.tan(angle_x) * k, math.tan(angle_y) * k])
    cm = channel_map()  # which input carries which electrode and stage (frontend.toml)
    axis = cm.axis[ch]
    share = np.where(cm.which[ch] == 0, (1 + u[axis]) / 2, (1 - u[axis]) / 2)
    gain = np.where(cm.stage[ch] == 3, 1.0, 1.0 / float(cfg.stage_gain_ratio))
    v = SIGNAL_MID + SIGNAL_PAIR_AMP * share * gain * sq + rng.normal(0.0, SIGNAL_NOISE, t.shape)
    out: np.ndarray = np.clip(np.rint(v), 0, 65535).astype(np.uint16)
    return out


def synth_frames(plan: int, n: int, angle_x_deg: float = 2.0, angle_y_deg: float = -1.0,
                 estimator: int | None = None, seed: int = 1) -> tuple[list[Any], int]:  # fmt: skip
    """n frames acquired back to back through the core's plan (orvs.dsp.Core.acquire)
    with test_signal, starting 1 ms after boot. Returns (orvs.windows.Frame list, plan)."""
    from orvs import dsp, windows

    cfg = dsp.CoreConfig.default().replace(plan=plan)
    if estimator is not None:
        cfg = cfg.replace(estimator=estimator)
    core = dsp.Core(cfg)
    rng = np.random.default_rng(seed)
    ax, ay = math.radians(angle_x_deg), math.radians(angle_y_deg)

    def sample_fn(ch: Any, t_ns: Any) -> np.ndarray:
        return test_signal(ch, t_ns, ax, ay, cfg, rng)

    out = []
    t0_ns = 1_000_000
    for _ in range(n):
        fr, _m = core.acquire(sample_fn, t0_ns)
        out.append(windows.Frame.from_core(fr))
        t0_ns = core.frame_end_ns  # back to back
    return out, plan


def _host(args_host: Path | None) -> Path:
    if args_host is None:  # OrvsError naming `make release` when not built
        return resources.host_binary(release=True)
    if not Path(args_host).is_file():
        raise OrvsError(f"{args_host}: no such host-port binary")
    return Path(args_host)


def _arm_elf() -> Path | None:
    """The `make arm` image if there is one (none in an installed wheel)."""
    elf = resources.arm_elf() if resources.source_root() is not None else None
    return elf if elf is not None and elf.is_file() else None


def arm_sizes() -> tuple[int | None, int | None]:
    elf = _arm_elf()
    if elf is None:
        return None, None
    from orvs.fwtool.build import elf_sizes

    s = elf_sizes(elf)
    return s["flash_bytes"], s["ram_bytes"]


def host_run(host: Path, windows_file: Path, params: list[str], workdir: Path) -> bytes:
    """orvs_host's MAVLink output for windows_file (the measurements' skew and
    validity: the host port computes what the image computes)."""
    out = workdir / "out.mavlink"
    cmd = [str(host), "--windows", str(windows_file), "--out", str(out), "--quiet"]
    for p in params:
        cmd += ["--param", p]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise OrvsError(f"{host} failed (exit {r.returncode}): {r.stderr.strip()[-400:]}")
    return out.read_bytes()


def bench_elf() -> Path:
    """orvs_core_bench.elf of `make arm` (the core and app as the image links them)."""
    elf = resources.build_dir("arm") / "ports" / "stm32f4" / "orvs_core_bench.elf"
    if not elf.is_file():
        raise OrvsError(f"{elf}: not built; run `make arm`")
    return elf


ARM_FRAMES_MAX = 12  # frames per case in the emulator (~0.2-0.4 s each; counts repeat)


def bench(frames: int = 200, cpi: float = DEFAULT_CPI, host: Path | None = None,
          progress: bool = True) -> dict[str, Any]:  # fmt: skip
    """Every plan x estimator and the extra cases; returns the JSON object. The
    cost figures are ARM counts (orvs.fwtool.armbench); `cpi` is no longer used
    (it scaled x86 counts)."""
    from tqdm import tqdm

    from orvs import protocol, status, windows
    from orvs.fwtool import armbench

    del cpi
    exe = _host(host)
    combos = [(p, e) for p in PLANS for e in ESTIMATORS]
    bar = tqdm(total=len(combos) + 2, desc="bench", file=sys.stderr, disable=not progress)
    arm = armbench.bench_arm(bench_elf(), frames=min(frames, ARM_FRAMES_MAX), progress=bar.update)
    rows = {(r["plan"], r["estimator"]): r for r in arm["results"]}
    with tempfile.TemporaryDirectory(prefix="orvs-bench-") as tmp_s:
        tmp = Path(tmp_s)
        for plan in PLANS:
            fr, _ = synth_frames(plan, frames)
            wf = tmp / f"plan{plan}.orvw"
            windows.write_windows(wf, fr, plan=plan)
            for est in ESTIMATORS:
                out = host_run(exe, wf, [f"ORVS_ESTIMATOR={est}"], tmp)
                meas = [m for m in protocol.parse(out) if m.get_type() == protocol.MEASUREMENT]
                if len(meas) != frames:
                    raise OrvsError(
                        f"plan {plan} estimator {est}: {len(meas)} measurements for {frames} frames"
                    )
                valid = sum(1 for m in meas if not m.status & status.invalid_mask())
                rows[(PLANS[plan], ESTIMATORS[est])] |= {
                    "xy_skew_us": round(float(np.mean([abs(m.xy_skew_us) for m in meas])), 2),
                    "samples_per_frame": round(float(np.mean([f.n for f in fr])), 1),
                    "valid_fraction": round(valid / len(meas), 3),
                }
    bar.close()
    flash, ram = arm_sizes()
    return {
        "flash_bytes": flash,
        "ram_bytes": ram,
        "mcu_hz": MCU_HZ,
        "frames_per_run": frames,
        "host_binary": str(exe),
        "conversion": "ARM instructions executed in Unicorn (orvs_core_bench.elf); "
        "M4 cycles by the per-class model in cycle_model; load = (iteration + sampling) "
        "cycles x rate_hz / mcu_hz",
        **arm,
    }


def run(args: argparse.Namespace) -> int:
    if args.frames < 2:
        raise OrvsError(f"--frames {args.frames}: expected at least 2")
    res = bench(args.frames, args.cpi, args.host, progress=cliargs.bars_wanted(args))
    if not cliargs.text_wanted(args):
        cliargs.emit_json(args, res)
        return 0
    print(f"{'case':12s} {'plan':13s} {'estimator':10s} {'rate Hz':>8s} {'ARM/meas':>9s} "
          f"{'M4 cyc/meas':>11s} {'ARM/iter':>9s} {'load %':>7s} {'slot %':>7s}")  # fmt: skip
    for r in [*res["results"], *res["cases"]]:
        print(f"{r['case']:12s} {r['plan']:13s} {r['estimator']:10s} {r['rate_hz']:8.1f} "
              f"{r['arm_instructions_per_measurement']:9d} {r['m4_cycles_per_measurement']:11d} "
              f"{r['arm_instructions_per_iteration']:9d} {r['cpu_load_percent']:7.1f} "
              f"{r['slot_percent']:7.1f}")  # fmt: skip
    for r in res["results"]:
        print(f"{r['plan']:13s} {r['estimator']:10s} X/Y skew {r['xy_skew_us']:.1f} us")
    for r in res.get("beacons", []):  # armbench.bench_multi's rows: through the loop
        print(f"beacons {r['beacons']}: {r['arm_instructions_per_frame']} ARM "
              f"({r['m4_cycles_per_frame']} M4 cycles) per frame, "
              f"{r['arm_instructions_per_measurement']} per measurement; "
              f"load {r['cpu_load_percent']:.1f} % at {r['rate_hz']:.0f} frames/s, "
              f"{r['output_hz']:.0f} Hz output")  # fmt: skip
    print(
        f"worst case {res['worst_case']}: {res['worst_case_slot_percent']:.1f} % of its slot; "
        f"M4F at {MCU_HZ / 1e6:.0f} MHz; flash {res['flash_bytes']} B, RAM {res['ram_bytes']} B "
        f"({'from ' + str(_arm_elf()) if res['flash_bytes'] is not None else 'no ARM image yet'})"
    )
    cliargs.emit_json(args, res)
    return 0
