"""The seed's fig. 15: a demonstration's throwing joints, recorded and reproduced by their DMPs."""

from __future__ import annotations

from pathlib import Path

from hilrt.motion import robot_model as rm
from hilrt.motion.demo_fit import DemoFit
from hilrt.types import SIDES


def fig_demo_fit(fit: DemoFit, out: Path, title: str = "") -> Path:
    """One panel per throwing joint: both arms recorded (solid) and the DMP (dashed); errors in the legend."""
    from hilrt.learn.figures import _plt

    plt = _plt()
    n = len(fit.joints)
    fig, axes = plt.subplots(n, 1, figsize=(7, 2.4 * n), sharex=True, squeeze=False)
    err = {(e.side, e.joint): e for e in fit.errors}
    colors = {"left": "tab:blue", "right": "tab:orange"}
    for k, j in enumerate(fit.joints):
        ax = axes[k][0]
        for s in SIDES:
            e = err[(s, j)]
            ax.plot(fit.t, fit.recorded[s][:, k], color=colors[s], lw=1.6, label=f"{s} recorded")
            ax.plot(
                fit.t,
                fit.dmp[s][:, k],
                color=colors[s],
                lw=1.2,
                ls="--",
                label=f"{s} DMP (RMS {e.rms * 1000:.1f} mrad)",
            )
        ax.set_ylabel(f"{rm.SEED_NAMES[j]}\n{j} (rad)")
        ax.legend(fontsize=7, loc="best")
        ax.grid(alpha=0.3)
    axes[-1][0].set_xlabel(
        f"time from the first movement onset (s; onset at {fit.onset:.2f} s of the recording)"
    )
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


__all__ = ["fig_demo_fit"]
