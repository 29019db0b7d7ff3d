"""An experiment's figures: reference vs actual, tracking error, phase plane
s–ṡ, control input, and end-effector paths across plant variants.

Drawn on ``matplotlib.figure.Figure`` objects, never through pyplot's global
state: importing or running this does not switch a notebook's backend.
"""

from __future__ import annotations

import numpy as np

from exorehab.metrics import path_spread

DPI = 120


def path_figure(path, exp, spec, subject, paths):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5.5 * len(paths), 5))
    axes = fig.subplots(1, len(paths), squeeze=False)
    for ax, (ctl, by_variant) in zip(axes[0], paths.items(), strict=True):
        for name, p in by_variant.items():
            ax.plot(p[:, 0], p[:, 2], lw=1, label=name)
        ax.set_title(f"{ctl}: spread {path_spread(list(by_variant.values())) * 1000:.1f} mm")
        ax.set_xlabel("x (m, forward)")
        ax.set_ylabel("z (m, up)")
        ax.axis("equal")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"{exp.name} — end-effector paths, task {spec.name}, subject {subject}")
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)


def figure(path, exp, spec, subject, results):
    from matplotlib.figure import Figure

    joints = spec.joints
    fig = Figure(figsize=(5.5 * len(joints), 12))
    axes = fig.subplots(4, len(joints), squeeze=False)
    for col, joint in enumerate(joints):
        for key, trial in results.items():
            i = trial.joint_names.index(joint)
            y = trial.q_meas if exp.measure == "sensor" else trial.q
            if key == next(iter(results)):
                axes[0, col].plot(trial.t, np.degrees(trial.q_des[:, i]), "k--", lw=1, label="reference")
            axes[0, col].plot(trial.t, np.degrees(y[:, i]), lw=1, label=key)
            axes[1, col].plot(trial.t, np.degrees(trial.q_des[:, i] - y[:, i]), lw=1, label=key)
            s = trial.log.get(f"s_{i}")
            if s is not None:
                axes[2, col].plot(s, np.gradient(s, trial.t), lw=0.6, label=key)
            axes[3, col].plot(trial.t, trial.tau[:, i], lw=0.8, label=key)
        axes[0, col].set_title(f"{joint}")
        axes[0, col].set_ylabel("angle (deg)")
        axes[1, col].set_ylabel("error (deg)")
        # s = λ·e + ė in rad/s for the sliding-mode laws that log it (e = q_d − q); the others have none.
        axes[2, col].set_xlabel("sliding variable s (rad/s)")
        axes[2, col].set_ylabel("ds/dt (rad/s²)")
        axes[2, col].set_title("phase plane: the sliding surface is s = 0", fontsize=9)
        if not axes[2, col].lines:
            axes[2, col].text(
                0.5, 0.5, "no law here logs s", ha="center", va="center", transform=axes[2, col].transAxes
            )
        axes[3, col].set_ylabel("torque (N·m)")
        for row in (0, 1, 3):
            axes[row, col].set_xlabel("time (s)")
        for a in axes[:, col]:
            a.grid(alpha=0.3)
        axes[0, col].legend(fontsize=8)
    fig.suptitle(f"{exp.name} — task {spec.name}, subject {subject}")
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
