"""Workspace figure like the paper's figure 9: sampled tip points and the ellipsoid."""

from __future__ import annotations

from pathlib import Path
from typing import Union

import numpy as np

from cdsm_ros.kinematics.workspace import WorkspaceResult

MAX_PLOTTED = 20_000     # points drawn; more only darkens the scatter and slows matplotlib


def plot_workspace(result: WorkspaceResult, path: Union[str, Path]) -> Path:
    """Draw the tip points (mm) and the ellipsoid, in 3D and in three projections.

    Parameters
    ----------
    result : WorkspaceResult
        A computed workspace.
    path : str or pathlib.Path
        PNG file to write.

    Returns
    -------
    pathlib.Path
        The file written.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    pts = result.points * 1e3
    if pts.shape[0] > MAX_PLOTTED:
        pts = pts[np.linspace(0, pts.shape[0] - 1, MAX_PLOTTED).astype(int)]
    s = result.stats
    e = s['ellipsoid']
    center, semi = np.array(e['center']) * 1e3, np.array(e['semi_axes']) * 1e3
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 40), np.linspace(0, np.pi, 20))
    ell = [center[i] + semi[i] * f for i, f in enumerate(
        (np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)))]
    color = np.linalg.norm(pts, axis=1)

    fig = plt.figure(figsize=(12, 9))
    ax = fig.add_subplot(2, 2, 1, projection='3d')
    sc = ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], c=color, s=1, cmap='viridis')
    ax.plot_wireframe(*ell, color='tab:orange', linewidth=0.3, alpha=0.5)
    ax.set_xlabel('x [mm]')
    ax.set_ylabel('y [mm]')
    ax.set_zlabel('z [mm]')
    ax.set_title('tip workspace and ellipsoid')
    fig.colorbar(sc, ax=ax, shrink=0.6, pad=0.12, label='distance from base [mm]')
    for k, (i, j, name) in enumerate(((0, 1, 'xy'), (0, 2, 'xz'), (1, 2, 'yz'))):
        a = fig.add_subplot(2, 2, k + 2)
        a.scatter(pts[:, i], pts[:, j], c=color, s=1, cmap='viridis')
        t = np.linspace(0, 2 * np.pi, 200)
        a.plot(center[i] + semi[i] * np.cos(t), center[j] + semi[j] * np.sin(t),
               color='tab:orange', linewidth=1)
        a.set_xlabel(f'{name[0]} [mm]')
        a.set_ylabel(f'{name[1]} [mm]')
        a.set_aspect('equal', adjustable='datalim')
        a.set_title(f'{name} projection')
    fig.suptitle(
        f"reach {s['reach'] * 1e3:.2f} mm, ellipsoid {e['volume'] * 1e9:.0f} mm^3, hull "
        f"{s['convex_hull']['volume'] * 1e9:.0f} mm^3 ({s['samples']['valid']} samples, "
        f"seed {s['sampling']['seed']})")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
