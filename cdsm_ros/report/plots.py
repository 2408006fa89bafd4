"""PNG figures: a trial's (tip, angles, lengths, holds) and a workspace's (paper figure 9).

The one home of the suite's plotting. Figures are plain :class:`matplotlib.figure.Figure`
objects drawn by the Agg canvas: no pyplot, so no backend to choose and no display needed
(robots, CI), and nothing global changes for a program that imports this module.
Lengths are drawn in millimetres and angles in radians, as in the paper's figures.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, TYPE_CHECKING, Union

import matplotlib
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
import numpy as np

if TYPE_CHECKING:   # the kinematics are not needed to draw a trial
    from cdsm_ros.kinematics.workspace import WorkspaceResult

MM = 1e3
DPI = 110
MAX_PLOTTED = 20_000     # workspace points drawn; more only darkens the scatter and is slow


def _figure(figsize: tuple) -> Figure:
    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)    # attaches itself: savefig and tight_layout draw with Agg
    return fig


def _save(fig: Figure, path: Union[str, Path]) -> Path:
    path = Path(path)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    return path


def _equal_3d(ax: Any, pts: np.ndarray) -> None:
    lo, hi = np.nanmin(pts, axis=0), np.nanmax(pts, axis=0)
    mid, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, 1e-6)
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)


def tip_trajectory(path: Path, xyz: np.ndarray, source: str) -> Path:
    """Tip in 3D and its XY, XZ, YZ projections; ``xyz`` (k, 3) [m]."""
    p = xyz * MM
    fig = _figure((10, 8))
    ax = fig.add_subplot(2, 2, 1, projection='3d')
    ax.plot(p[:, 0], p[:, 1], p[:, 2], lw=1.2)
    ax.scatter(*p[0], color='g', label='start')
    ax.scatter(*p[-1], color='r', label='end')
    ax.set_xlabel('x [mm]')
    ax.set_ylabel('y [mm]')
    ax.set_zlabel('z [mm]')
    ax.legend(loc='upper left', fontsize=8)
    _equal_3d(ax, p)
    for k, (i, j, name) in enumerate(((0, 1, 'XY'), (0, 2, 'XZ'), (1, 2, 'YZ')), start=2):
        a = fig.add_subplot(2, 2, k)
        a.plot(p[:, i], p[:, j], lw=1.2)
        a.plot(p[0, i], p[0, j], 'go')
        a.plot(p[-1, i], p[-1, j], 'ro')
        a.set_xlabel(f'{"xyz"[i]} [mm]')
        a.set_ylabel(f'{"xyz"[j]} [mm]')
        a.set_title(f'{name} projection')
        a.set_aspect('equal', adjustable='datalim')
        a.grid(True, alpha=0.3)
    fig.suptitle(f'Tip trajectory ({source})')
    return _save(fig, path)


def over_time(path: Path, title: str, unit: str, names: Sequence[str],
              t_meas: Optional[np.ndarray], measured: Optional[np.ndarray],
              t_cmd: Optional[np.ndarray], commanded: Optional[np.ndarray],
              scale: float = 1.0) -> Path:
    """Measured (solid) and commanded (dashed, step-wise) values per channel vs time."""
    fig = _figure((10, 5))
    ax = fig.subplots()
    colors = matplotlib.rcParams['axes.prop_cycle'].by_key()['color']
    for i, name in enumerate(names):
        c = colors[i % len(colors)]
        if measured is not None and t_meas is not None:
            ax.plot(t_meas, measured[:, i] * scale, color=c, lw=1.3, label=f'{name} measured')
        if commanded is not None and t_cmd is not None:
            ax.step(t_cmd, commanded[:, i] * scale, where='post', color=c, ls='--', lw=1.0,
                    label=f'{name} commanded')
    ax.set_xlabel('time [s]')
    ax.set_ylabel(unit)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    return _save(fig, path)


def tracking_error(path: Path, t: np.ndarray, err: np.ndarray, names: Sequence[str]) -> Path:
    """Measured - commanded motor angle [rad] per motor vs time."""
    fig = _figure((10, 4))
    ax = fig.subplots()
    for i, name in enumerate(names):
        ax.plot(t, err[:, i], lw=1.0, label=name)
    ax.axhline(0.0, color='k', lw=0.5)
    ax.set_xlabel('time [s]')
    ax.set_ylabel('measured - commanded [rad]')
    ax.set_title('Motor tracking error')
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def distinct_colors(n: int) -> np.ndarray:
    """Return ``n`` pairwise different RGBA colours, shape (n, 4).

    Up to 10 the default ``tab10`` colours, up to 20 ``tab20``, beyond that evenly spaced
    along ``turbo`` (so no colour repeats however many holds a trial has).
    """
    if n <= 20:
        return np.asarray(matplotlib.colormaps['tab10' if n <= 10 else 'tab20'](np.arange(n)),
                          float).reshape(n, 4)
    return np.asarray(matplotlib.colormaps['turbo'](np.linspace(0.0, 1.0, n)), float)


def backbone_shapes(path: Path, shapes: List[np.ndarray], labels: List[str],
                    title: str = 'Backbone shapes',
                    numbers: Optional[Sequence[str]] = None) -> Path:
    """Backbones (each (m, 3) [m]) in 3D and in the XZ plane, like the paper's figs. 7/8.

    Every backbone has a colour of its own (:func:`distinct_colors`); ``numbers`` (e.g. the
    hold numbers) are written beside each tip.
    """
    fig = _figure((11, 5))
    ax = fig.add_subplot(1, 2, 1, projection='3d')
    side = fig.add_subplot(1, 2, 2)
    pts = np.concatenate(list(shapes) + [np.zeros((1, 3))]) * MM
    colors = distinct_colors(len(shapes))
    tags: List[Optional[str]] = list(numbers) if numbers is not None else [None] * len(shapes)
    for shape, label, color, number in zip(shapes, labels, colors, tags):
        s = shape * MM
        ax.plot(s[:, 0], s[:, 1], s[:, 2], lw=2.5, label=label, color=color)
        ax.scatter(*s[-1], color=color, s=15)
        side.plot(s[:, 0], s[:, 2], lw=2.5, color=color, label=label)
        side.plot(s[-1, 0], s[-1, 2], 'o', color=color, ms=4)
        if number is not None:
            ax.text(*s[-1], f' {number}', color=color, fontsize=7)
            side.annotate(number, (s[-1, 0], s[-1, 2]), xytext=(3, 3),
                          textcoords='offset points', color=color, fontsize=7)
    ax.set_xlabel('x [mm]')
    ax.set_ylabel('y [mm]')
    ax.set_zlabel('z [mm]')
    _equal_3d(ax, pts)
    side.set_xlabel('x [mm]')
    side.set_ylabel('z [mm]')
    side.set_title('XZ plane')
    side.set_aspect('equal', adjustable='datalim')
    side.grid(True, alpha=0.3)
    side.legend(fontsize=7 if len(shapes) <= 12 else 5, loc='center left',
                bbox_to_anchor=(1.02, 0.5), ncol=1 + len(shapes) // 15)
    fig.suptitle(title)
    return _save(fig, path)


def plot_workspace(result: WorkspaceResult, path: Union[str, Path]) -> Path:
    """Draw a workspace like the paper's figure 9: the tip points (mm) and the ellipsoids.

    The tip points are coloured by their distance from the base; drawn with them are the
    axis-aligned ellipsoid of the statistics (the paper's kind, orange) and the
    minimum-volume enclosing ellipsoid (MVEE, red, dashed in the projections), as wireframes
    in 3D and as outlines of their projections in the xy, xz and yz planes.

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

    fig = _figure((12, 9))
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
    return _save(fig, path)


def calibration_residuals(path: Path, before: Sequence[float], after: Sequence[float]) -> Path:
    """RMS tip error [m] per hold before and after a calibration, as bars (drawn in mm)."""
    fig = _figure((10, 4))
    ax = fig.subplots()
    k = np.arange(1, len(before) + 1)
    ax.bar(k - 0.2, np.asarray(before) * MM, width=0.4, label='before (configured)')
    ax.bar(k + 0.2, np.asarray(after) * MM, width=0.4, label='after (fitted)')
    ax.set_xlabel('hold')
    ax.set_ylabel('RMS tip error [mm]')
    ax.set_title('Measured vs model tip, per hold')
    ax.grid(True, axis='y', alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def calibration_tips(path: Path, measured: np.ndarray, before: np.ndarray,
                     after: np.ndarray) -> Path:
    """Measured tips and the model's before and after a calibration, (N, 3) [m] each.

    In the tracker frame: 3D and the XY projection.
    """
    fig = _figure((11, 5))
    ax = fig.add_subplot(1, 2, 1, projection='3d')
    top = fig.add_subplot(1, 2, 2)
    for pts, marker, size, color, label in (
            (measured, '.', 4, 'k', 'measured'), (before, 'x', 12, 'tab:red', 'model before'),
            (after, '+', 12, 'tab:green', 'model after')):
        p = pts * MM
        ax.scatter(p[:, 0], p[:, 1], p[:, 2], label=label, marker=marker, s=size, color=color)
        top.scatter(p[:, 0], p[:, 1], label=label, marker=marker, s=size, color=color)
    ax.set_xlabel('x [mm]')
    ax.set_ylabel('y [mm]')
    ax.set_zlabel('z [mm]')
    _equal_3d(ax, np.concatenate([measured, before, after]) * MM)
    ax.legend(loc='upper left', fontsize=8)
    top.set_xlabel('x [mm]')
    top.set_ylabel('y [mm]')
    top.set_title('XY projection (tracker frame)')
    top.set_aspect('equal', adjustable='datalim')
    top.grid(True, alpha=0.3)
    fig.suptitle('Tracked tip and model tip (tracker frame)')
    return _save(fig, path)


def written(paths: Dict[str, Path]) -> Dict[str, str]:
    """Plot name -> file name (for summary.json)."""
    return {k: v.name for k, v in paths.items()}
