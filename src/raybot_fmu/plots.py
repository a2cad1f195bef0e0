"""Figures of a run (matplotlib, headless): what the CLI writes beside its CSV files."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after the backend is chosen)
import numpy as np  # noqa: E402


def _save(fig, title: str, path: Path, missing: Sequence[str] = ()) -> Path:
    """Title the figure (and name the `missing` points: runs that failed), lay it out, write it to path and release
    it."""
    fig.suptitle(title + (f"\nmissing (the run failed): {'; '.join(missing)}" if missing else ""))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_run(out: dict, model, path: Path) -> Path:
    """Joint coordinates and the root body's position over time, one panel each."""
    t = out["time"]
    fig, (ax_joint, ax_pos) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for k, name in enumerate(model.body.coordinate_names):
        ax_joint.plot(t, out["eta"][:, k], label=name)
    ax_joint.set_ylabel("joint coordinate [rad or m]")
    if model.body.coordinate_names:
        ax_joint.legend(loc="upper right", fontsize="small")
    # a free vehicle: where its root body goes; one hung from the world: its last body
    attached = any(j.parent == "world" for j in model.spec.joints)
    shown = model.body.n_bodies - 1 if attached else model.root
    name = model.body.body_names[shown]
    for k, axis in enumerate("xyz"):
        ax_pos.plot(t, out["r"][:, shown, k], label=f"{name} {axis}")
    ax_pos.set_ylabel("position [m]")
    ax_pos.set_xlabel("time [s]")
    ax_pos.legend(loc="upper right", fontsize="small")
    title = f"{model.spec.name}: {model.body.n_bodies} bodies, sampled every {np.diff(t[:2])[0]:g} s"
    return _save(fig, title, path)


def plot_tailbeat_sweep(table: np.ndarray, path: Path, vehicle: str, missing: Sequence[str] = ()) -> Path:
    """Seed Fig. 10: tail amplitude vs frequency (top) and cruising speed vs frequency (bottom); the `missing`
    frequencies named in the title."""
    f, amplitude, speed, strouhal = table.T
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(6, 7), sharex=True)
    top.plot(f, amplitude * 100, "o-", color="tab:blue", label="simulation")
    top.set_ylabel("tail-tip amplitude, peak to peak [cm]")
    bottom.plot(f, speed * 100, "o-", color="tab:blue", label="simulation")
    for fk, uk, st in zip(f, speed, strouhal):
        bottom.annotate(f"St {st:.2f}", (fk, uk * 100), textcoords="offset points", xytext=(4, -12), fontsize=8)
    bottom.set_ylabel("cruising speed [cm/s]")
    bottom.set_xlabel("tailbeat frequency [Hz]")
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    return _save(fig, f"{vehicle}: tailbeat sweep (seed Fig. 10)", path, missing)


def plot_glide(table: np.ndarray, regimes: list[str], path: Path, vehicle: str, missing: Sequence[str] = ()) -> Path:
    """Seed Fig. 5C: speed along the path vs glide angle, one point per ballast trim (columns x_b, angle, speed),
    marked by its regime: steady glides with the disc level joined; steady dives, nose-up falls and unsteady
    runs as separate markers (they are not glides); the `missing` trims named in the title."""
    x_b, gamma, speed = table.T
    regimes = np.array(regimes)
    fig, ax = plt.subplots(figsize=(6, 4.5))
    styles = {"glide": ("o-", "tab:blue", "steady glide, disc level"),
              "dive": ("v", "tab:purple", "steady dive, nose down (not a glide)"),
              "nose-up fall": ("^", "tab:green", "steady fall, nose up (not a glide)"),
              "not steady": ("o", "tab:red", "not steady within the run")}
    for name, (style, color, label) in styles.items():
        pick = regimes == name
        if pick.any():
            order = np.argsort(gamma[pick])
            ax.plot(gamma[pick][order], speed[pick][order] * 100, style, color=color, label=label,
                    mfc=color if name == "glide" else "none")
    ax.legend(loc="upper right", fontsize="small")
    for g, u, x in zip(gamma, speed, x_b):
        ax.annotate(f"x_b {x * 100:+.0f} cm", (g, u * 100), textcoords="offset points", xytext=(4, 4), fontsize=8)
    ax.set_xlabel("glide angle below horizontal [deg]")
    ax.set_ylabel("speed along the glide path [cm/s]")
    ax.grid(alpha=0.3)
    return _save(fig, f"{vehicle}, ballasted: passive glides (seed Fig. 5C)", path, missing)


def plot_maneuver(res: dict, path: Path, vehicle: str) -> Path:
    """Seed Fig. 11: position, roll/pitch/yaw and joint coordinates of one manoeuvre."""
    t = res["time"]
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for k, label in enumerate(("x", "y", "z")):
        axes[0].plot(t, res["position"][:, k], label=label)
    axes[0].set_ylabel("position [m]")
    for k, label in enumerate(("roll", "pitch", "yaw")):
        axes[1].plot(t, res["rpy"][:, k], label=label)
    axes[1].set_ylabel("attitude [deg]")
    for k, name in enumerate(res["coordinates"]):
        axes[2].plot(t, res["eta"][:, k], label=name, lw=0.8)
    axes[2].set_ylabel("joint coordinates [rad]")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", fontsize="x-small", ncol=3)
    return _save(fig, f"{vehicle}: {res['name']} (seed Fig. 11)", path)
