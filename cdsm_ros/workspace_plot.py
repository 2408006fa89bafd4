"""Workspace figure like the paper's figure 9: sampled tip points and the ellipsoids.

Drawn: the tip points coloured by their distance from the base, the axis-aligned ellipsoid
of the statistics (the paper's kind, orange) and the minimum-volume enclosing ellipsoid
(MVEE, red, dashed in the projections), as wireframes in 3D and as outlines of their
projections in the xy, xz and yz planes.
"""

from __future__ import annotations

from pathlib import Path
from typing import Union

import numpy as np

from cdsm_ros.kinematics.workspace import WorkspaceResult

MAX_PLOTTED = 20_000     # points drawn; more only darkens the scatter and slows matplotlib


def plot_workspace(result: WorkspaceResult, path: Union[str, Path]) -> Path:
    """Draw the tip points (mm) and both ellipsoids, in 3D and in three projections.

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
    m = s.get('mvee') or {}
    has_mvee = m.get('matrix') is not None
    if has_mvee:
        m_center = np.array(m['center']) * 1e3
        m_shape = np.linalg.inv(np.array(m['matrix'])) * 1e6     # A^-1 [mm^2]
        m_map = np.array(m['rotation']) * (np.array(m['semi_axes']) * 1e3)  # unit ball -> mm
        unit = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)])
        mv = m_center[:, None, None] + np.einsum('ij,jkl->ikl', m_map, unit)

    fig = plt.figure(figsize=(12, 9))
    ax = fig.add_subplot(2, 2, 1, projection='3d')
    sc = ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], c=color, s=1, cmap='viridis')
    ax.plot_wireframe(*ell, color='tab:orange', linewidth=0.3, alpha=0.5,
                      label=f"axis-aligned ellipsoid {e['volume'] * 1e9:.0f} mm^3")
    if has_mvee:
        ax.plot_wireframe(*mv, color='tab:red', linewidth=0.3, alpha=0.4,
                          label=f"MVEE {m['volume'] * 1e9:.0f} mm^3")
    ax.legend(loc='upper left', fontsize='small')
    ax.set_xlabel('x [mm]')
    ax.set_ylabel('y [mm]')
    ax.set_zlabel('z [mm]')
    ax.set_title('tip workspace and ellipsoids')
    fig.colorbar(sc, ax=ax, shrink=0.6, pad=0.12, label='distance from base [mm]')
    for k, (i, j, name) in enumerate(((0, 1, 'xy'), (0, 2, 'xz'), (1, 2, 'yz'))):
        a = fig.add_subplot(2, 2, k + 2)
        a.scatter(pts[:, i], pts[:, j], c=color, s=1, cmap='viridis')
        t = np.linspace(0, 2 * np.pi, 200)
        a.plot(center[i] + semi[i] * np.cos(t), center[j] + semi[j] * np.sin(t),
               color='tab:orange', linewidth=1, label='axis-aligned ellipsoid')
        if has_mvee:
            # The outline of a projected ellipsoid: the ellipse of the 2x2 block of A^-1.
            chol = np.linalg.cholesky(m_shape[np.ix_([i, j], [i, j])])
            outline = m_center[[i, j], None] + chol @ np.stack([np.cos(t), np.sin(t)])
            a.plot(outline[0], outline[1], color='tab:red', linewidth=1, linestyle='--',
                   label='MVEE')
        if k == 0:
            a.legend(loc='upper right', fontsize='small')
        a.set_xlabel(f'{name[0]} [mm]')
        a.set_ylabel(f'{name[1]} [mm]')
        a.set_aspect('equal', adjustable='datalim')
        a.set_title(f'{name} projection')
    fig.suptitle(
        f"reach {s['reach'] * 1e3:.2f} mm, axis-aligned ellipsoid {e['volume'] * 1e9:.0f} "
        f"mm^3, MVEE {m.get('volume', 0.0) * 1e9:.0f} mm^3, hull "
        f"{s['convex_hull']['volume'] * 1e9:.0f} mm^3 ({s['samples']['valid']} samples, "
        f"seed {s['sampling']['seed']})")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
