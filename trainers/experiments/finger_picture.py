"""``tactile-rl reproduce finger``: a drawing of the simulated finger in its three movements.

Draws the finger's kinematics (MCP, PIP, DIP, tip; the pad and the MEMS array) from the
simulated joint angles of one scripted free, tap and slide movement, a few instants of each,
over the surface; writes ``finger.png`` and the drawn joint angles as ``finger.json``.
"""

from __future__ import annotations

import argparse

import numpy as np

from tactile_rl.envs.finger.model import MM, FingerGeometry
from tactile_rl.envs.finger.scripted import MOVEMENTS, ScriptedRecorder
from tactile_rl.envs.finger.simulation import FingerConfig
from tactile_rl.trainers.experiments import run_as_script
from tactile_rl.trainers.experiments.finger_data import write_json
from tactile_rl.trainers.options.figures import finger_picture_arguments as add_arguments


def joint_points_mm(geometry: FingerGeometry, joints_rad: np.ndarray) -> np.ndarray:
    """[4, 2] (x, z) of MCP, PIP, DIP and tip for MCP/PIP/DIP angles (flexion turns down)."""
    lengths = (geometry.proximal_mm, geometry.middle_mm, geometry.distal_mm)
    points = [np.array([0.0, geometry.mcp_height_mm])]
    angle = 0.0
    for length, q in zip(lengths, joints_rad, strict=True):
        angle += q
        points.append(points[-1] + length * np.array([np.cos(angle), -np.sin(angle)]))
    return np.stack(points)


def run(args: argparse.Namespace) -> int:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    config = FingerConfig(surface=args.surface)
    recorder = ScriptedRecorder(config, seed=args.seed)
    geometry = config.geometry
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2), sharey=True)
    drawn: dict[str, list[list[float]]] = {}
    for ax, kind in zip(axes, MOVEMENTS, strict=True):
        recorder.perform(kind)
        trace = recorder.simulation.last_trace
        assert trace is not None
        instants = np.linspace(0, len(trace.tendon_m) - 1, 5).astype(int)
        if kind == "tap":  # the impact comes early: show it
            instants = np.array([0, 60, 110, 170, 374])
        drawn[kind] = trace.joints_rad[instants].tolist()
        for n, i in enumerate(instants):
            shade = plt.cm.viridis(n / (len(instants) - 1))
            points = joint_points_mm(geometry, trace.joints_rad[i])
            ax.plot(points[:, 0], points[:, 1], "-o", color=shade, lw=3, ms=4,
                    label=f"t = {i * geometry.timestep_s:.2f} s")
            mems = trace.mems_pos_m[i, [0, 2]] / MM
            ax.plot(*mems, "s", color="crimson", ms=4)
            if n == 2 and trace.pad_normal_n[i] > 0.05:
                ax.annotate(f"{trace.pad_normal_n[i]:.1f} N", mems + np.array([1.5, -4.0]),
                            fontsize=7, color="crimson")
        ax.axhspan(-8, 0, color="0.8")
        ax.text(2, -5.5, f"surface ({args.surface.replace('_', ' ')})", fontsize=8)
        ax.plot(0, geometry.mcp_height_mm, "ks", ms=8)
        ax.set_title(f"{kind}: tendon {trace.tendon_m[0] * 1e3:.1f} -> "
                     f"{trace.tendon_m[-1] * 1e3:.1f} mm")
        ax.set_aspect("equal")
        ax.set_xlim(-8, 100)
        ax.set_ylim(-8, 60)
        ax.set_xlabel("x (mm)")
    axes[0].set_ylabel("z (mm)")
    axes[0].legend(fontsize=7, loc="upper right")
    fig.suptitle("Simulated finger (MCP servo, PIP+DIP on one tendon): joint positions over "
                 "0.33 s; red squares: MEMS array")
    fig.tight_layout()
    args.out.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out / "finger.png", dpi=110)
    plt.close(fig)
    write_json(args.out / "finger.json", {"surface": args.surface, "joints_rad": drawn})
    print(f"wrote {args.out / 'finger.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_as_script(add_arguments, run, __doc__))
