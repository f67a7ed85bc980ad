"""Figures (matplotlib, Agg). Plotting never runs inside a simulation loop: it reads results."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from portsim.paper.simulation import FormationResult  # noqa: E402
from portsim.core.geometry import body_corners  # noqa: E402
from portsim.util.output import PNG_METADATA  # noqa: E402



def formation_figure(result: FormationResult, title: str, out_png: Path, pair: int = 0) -> None:
    """Four panels shaped like the paper's Figs. 8-11, 14, 15."""
    r, p = result, pair
    t = r.t_s
    fig, ax = plt.subplots(2, 2, figsize=(11, 8))
    a = ax[0, 0]
    a.plot(t, r["x_e_m"][:, p], label="longitudinal x_e")
    a.plot(t, r["y_e_m"][:, p], label="lateral y_e")
    a.set(xlabel="t [s]", ylabel="error [m]", title="(a) position errors")
    a.legend()
    a = ax[0, 1]
    a.plot(t, r["theta_e_rad"][:, p], label="heading error theta_e [rad]")
    a.plot(t, r["follower_omega_radps"][:, p], label="follower omega [rad/s]")
    a.plot(t, r["leader_omega_radps"][:, p], ls="--", label="leader omega [rad/s]")
    a.set(xlabel="t [s]", title="(b) heading error and angular velocity")
    a.legend()
    a = ax[1, 0]
    a.plot(t, r["leader_v_mps"][:, p], label="leader v")
    a.plot(t, r["follower_v_mps"][:, p], label="follower v")
    a.set(xlabel="t [s]", ylabel="speed [m/s]", title="(c) linear velocities")
    a.legend()
    a = ax[1, 1]
    a.plot(r["leader_x_m"][:, p], r["leader_y_m"][:, p], label="leader (front axle)")
    a.plot(r["follower_x_m"][:, p], r["follower_y_m"][:, p], label="follower (rear axle)")
    b = r.config.body
    for k, style in ((0, ":"), (-1, "-")):
        for who, ext, colour in (("leader", b.leader_extents(), "C0"), ("follower", b.follower_extents(), "C1")):
            c = body_corners(r[f"{who}_x_m"][k, p], r[f"{who}_y_m"][k, p], r[f"{who}_theta_rad"][k, p], ext[0], ext[1], b.width_m)
            c = np.vstack([c, c[:1]])
            a.plot(c[:, 0], c[:, 1], style, color=colour, lw=1)
    a.set(xlabel="x [m]", ylabel="y [m]", title="(d) paths, bodies at start (dotted) and end")
    a.set_aspect("equal", adjustable="datalim")
    a.legend()
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out_png, dpi=90, metadata=PNG_METADATA)
    plt.close(fig)
