"""PNG figures of a trial (matplotlib, Agg backend: no display needed).

Lengths are drawn in millimetres and angles in radians, as in the paper's figures.
"""

from __future__ import annotations

from pathlib import Path
from typing import Dict, List, Optional, Sequence

import matplotlib

matplotlib.use('Agg')   # files only; must precede pyplot (no display on robots/CI)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

MM = 1e3
DPI = 110


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def _equal_3d(ax, pts: np.ndarray) -> None:
    lo, hi = np.nanmin(pts, axis=0), np.nanmax(pts, axis=0)
    mid, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, 1e-6)
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)


def tip_trajectory(path: Path, xyz: np.ndarray, source: str) -> Path:
    """Tip in 3D and its XY, XZ, YZ projections; ``xyz`` (k, 3) [m]."""
    p = xyz * MM
    fig = plt.figure(figsize=(10, 8))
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
    fig, ax = plt.subplots(figsize=(10, 5))
    colors = plt.rcParams['axes.prop_cycle'].by_key()['color']
    for i, name in enumerate(names):
        c = colors[i % len(colors)]
        if measured is not None:
            ax.plot(t_meas, measured[:, i] * scale, color=c, lw=1.3, label=f'{name} measured')
        if commanded is not None:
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
    fig, ax = plt.subplots(figsize=(10, 4))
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
        return np.asarray(plt.get_cmap('tab10' if n <= 10 else 'tab20')(np.arange(n)),
                          float).reshape(n, 4)
    return np.asarray(plt.get_cmap('turbo')(np.linspace(0.0, 1.0, n)), float)


def backbone_shapes(path: Path, shapes: List[np.ndarray], labels: List[str],
                    title: str = 'Backbone shapes',
                    numbers: Optional[Sequence[str]] = None) -> Path:
    """Backbones (each (m, 3) [m]) in 3D and in the XZ plane, like the paper's figs. 7/8.

    Every backbone has a colour of its own (:func:`distinct_colors`); ``numbers`` (e.g. the
    hold numbers) are written beside each tip.
    """
    fig = plt.figure(figsize=(11, 5))
    ax = fig.add_subplot(1, 2, 1, projection='3d')
    side = fig.add_subplot(1, 2, 2)
    pts = np.concatenate(list(shapes) + [np.zeros((1, 3))]) * MM
    colors = distinct_colors(len(shapes))
    numbers = list(numbers) if numbers is not None else [None] * len(shapes)
    for shape, label, color, number in zip(shapes, labels, colors, numbers):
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


def written(paths: Dict[str, Path]) -> Dict[str, str]:
    """Plot name -> file name (for summary.json)."""
    return {k: v.name for k, v in paths.items()}
