"""Figures for ``orvs ahrs run``: innovations over the flight (Fig. 7.12) and
their spectra (Fig. 7.13), attitude error against truth for simulated flights."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from orvs import atomic
from orvs_ahrs.consistency import spectrum
from orvs_ahrs.results import EkfResult


def _save(fig: object, path: Path) -> Path:
    with atomic.replacing(path) as tmp:
        fig.savefig(tmp, dpi=100)  # type: ignore[attr-defined]
    return path


def plot_innovations(res: EkfResult, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for name, inn in res.innovations.items():
        if len(inn.t) < 8:
            continue
        z = inn.z[inn.accepted]
        t = inn.t[inn.accepted]
        fig, axes = plt.subplots(inn.dof, 2, figsize=(11, 2.4 * inn.dof), squeeze=False)
        for i in range(inn.dof):
            ax = axes[i, 0]
            ax.plot(t, z[:, i], lw=0.4)
            sig = np.sqrt(inn.s_diag[inn.accepted][:, i])
            ax.plot(t, 2 * sig, "r", lw=0.6)
            ax.plot(t, -2 * sig, "r", lw=0.6)
            ax.set_ylabel(f"{name}[{i}] ({inn.units})")
            if len(t) > 64:
                f, p = spectrum(t, z[:, i : i + 1])
                axes[i, 1].semilogy(f, p[:, 0], lw=0.7)
                axes[i, 1].set_ylabel(f"PSD ({inn.units}^2/Hz)")
        axes[-1, 0].set_xlabel("time (s)")
        axes[-1, 1].set_xlabel("frequency (Hz)")
        axes[0, 0].set_title(f"{name} innovations with +/-2 sigma (Fig. 7.12)")
        axes[0, 1].set_title("spectra (Fig. 7.13)")
        fig.tight_layout()
        paths.append(_save(fig, out / f"innovations_{name}.png"))
        plt.close(fig)
    return paths


def plot_errors(t: np.ndarray, err_deg: np.ndarray, sigma_deg: np.ndarray, out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(10, 7), sharex=True)
    for i, lab in enumerate(("roll", "pitch", "yaw")):
        axes[i].plot(t, err_deg[:, i], lw=0.6, label="error")
        axes[i].plot(t, sigma_deg[:, i], "r", lw=0.6, label="+/-1 sigma")
        axes[i].plot(t, -sigma_deg[:, i], "r", lw=0.6)
        axes[i].set_ylabel(f"{lab} (deg)")
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    p = _save(fig, out / "attitude_error.png")
    plt.close(fig)
    return p
