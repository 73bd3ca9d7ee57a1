"""PNG figures of a session report (matplotlib, Agg backend: no display needed).

Each function takes the :class:`wmds_bringup.core.report.Summary` and a folder,
writes at most one PNG and returns its file name, or ``None`` when the session
holds no data for it.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import matplotlib

matplotlib.use('Agg')

import matplotlib.pyplot as plt  # noqa: E402 - after the backend is chosen
import numpy as np  # noqa: E402

from . import metrics  # noqa: E402
from .report import Summary  # noqa: E402

__all__ = ['write_figures']

_WHEELS = ('wheel 1 (front)', 'wheel 2 (rear left)', 'wheel 3 (rear right)')


def _save(fig: plt.Figure, folder: Path, name: str) -> str:
    fig.tight_layout()
    fig.savefig(folder / name, dpi=110)
    plt.close(fig)
    return name


def _cdf(ax: plt.Axes, values: np.ndarray, label: str | None = None) -> None:
    v, p = metrics.cdf(values)
    if v.size:
        ax.step(v, p, where='post', label=label)
    ax.set_ylabel('fraction of samples (CDF)')
    ax.set_ylim(0.0, 1.02)
    ax.grid(True, alpha=0.3)


def trajectory(s: Summary, folder: Path) -> str | None:
    """XY trajectory with the 80/90/95 % quantile circles of the displacement."""
    if 'x' not in s.series:
        return None
    fig, ax = plt.subplots(figsize=(6.5, 6.0))
    ax.plot(s.series['x'], s.series['y'], lw=1.2, label='base CG (/wmds/odom)')
    ax.plot([0.0], [0.0], 'k+', ms=10, label='origin (start)')
    phi = np.linspace(0.0, 2.0 * np.pi, 361)
    for q, style in ((80, ':'), (90, '--'), (95, '-.')):
        r = s.keys.get(f'displacement_q{q}_m')
        if r is not None:
            ax.plot(r * np.cos(phi), r * np.sin(phi), style, lw=1.0,
                    label=f'Q{q} = {r:.2f} m')
    ax.set_aspect('equal', adjustable='datalim')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_title('Trajectory and displacement quantiles')
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, folder, 'trajectory.png')


def speed_accel_cdf(s: Summary, folder: Path) -> str | None:
    """Plot the CDFs of the base speed and of its horizontal acceleration."""
    if 'speed' not in s.series and 'accel' not in s.series:
        return None
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10.0, 4.0))
    if 'speed' in s.series:
        _cdf(a1, s.series['speed'])
    a1.set_xlabel('speed [m/s]')
    a1.set_title('Speed')
    if 'accel' in s.series:
        _cdf(a2, s.series['accel'])
    a2.set_xlabel('horizontal acceleration [m/s²]')
    a2.set_title('Acceleration')
    return _save(fig, folder, 'cdf_speed_accel.png')


def power_cdf(s: Summary, folder: Path) -> str | None:
    """Plot the CDFs of |traction power| and |steer power| per wheel."""
    if 'traction_power' not in s.series:
        return None
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10.0, 4.0))
    for i, label in enumerate(_WHEELS):
        _cdf(a1, np.abs(s.series['traction_power'][:, i]) * 1e-3, label)
        _cdf(a2, np.abs(s.series['steer_power'][:, i]) * 1e-3, label)
    a1.set_xlabel('|traction power| [kW]')
    a1.set_title('Traction power per wheel')
    a2.set_xlabel('|steer power| [kW]')
    a2.set_title('Steer power per wheel')
    a1.legend(fontsize=8)
    return _save(fig, folder, 'cdf_power.png')


def friction_cdf(s: Summary, folder: Path) -> str | None:
    """CDF of the friction demand per wheel."""
    if 'mu' not in s.series:
        return None
    fig, ax = plt.subplots(figsize=(6.5, 4.0))
    for i, label in enumerate(_WHEELS):
        _cdf(ax, s.series['mu'][:, i], label)
    ax.set_xlabel('friction demand μ [-]')
    ax.set_title('Friction demand per wheel')
    ax.legend(fontsize=8)
    return _save(fig, folder, 'cdf_friction.png')


def accel_error_cdf(s: Summary, folder: Path) -> str | None:
    """CDF of |reference − measured| for a_x, a_y and the yaw acceleration."""
    if 'accel_error' not in s.series:
        return None
    err = np.abs(s.series['accel_error'])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10.0, 4.0))
    _cdf(a1, err[:, 0], 'a_x')
    _cdf(a1, err[:, 1], 'a_y')
    a1.set_xlabel('|acceleration error| [m/s²]')
    a1.legend(fontsize=8)
    a1.set_title('Translational acceleration error')
    _cdf(a2, err[:, 2], 'yaw acceleration')
    a2.set_xlabel('|yaw acceleration error| [rad/s²]')
    a2.set_title('Yaw acceleration error')
    return _save(fig, folder, 'cdf_accel_error.png')


def time_plots(s: Summary, folder: Path) -> str | None:
    """Speed, accelerations (reference and measured), wheel torques, steer angles, power."""
    rows: list[Callable[[plt.Axes], None]] = []
    ser = s.series
    if 'speed' in ser:
        def speed(ax: plt.Axes) -> None:
            ax.plot(ser['odom_t'] - _t0(ser), ser['speed'])
            ax.set_ylabel('speed [m/s]')
        rows.append(speed)
    if 'ax' in ser:
        def accel(ax: plt.Axes) -> None:
            t = ser['imu_t'] - _t0(ser)
            ax.plot(t, ser['ax'], label='a_x measured')
            ax.plot(t, ser['ay'], label='a_y measured')
            if 'ref' in ser:
                tr = ser['err_t'] - _t0(ser)
                ax.plot(tr, ser['ref'][:, 0], '--', label='a_x reference')
                ax.plot(tr, ser['ref'][:, 1], '--', label='a_y reference')
            ax.set_ylabel('acceleration [m/s²]')
            ax.legend(fontsize=7, ncol=2)
        rows.append(accel)
    if 'wheel_torque' in ser:
        def torque(ax: plt.Axes) -> None:
            t = ser['power_t'] - _t0(ser)
            for i, label in enumerate(_WHEELS):
                ax.plot(t, ser['wheel_torque'][:, i], label=label)
            ax.set_ylabel('wheel torque [N m]')
            ax.legend(fontsize=7)

        def steer(ax: plt.Axes) -> None:
            t = ser['power_t'] - _t0(ser)
            for i, label in enumerate(_WHEELS):
                ax.plot(t, np.degrees(ser['steer_angle'][:, i]), label=label)
            ax.set_ylabel('steer angle [°]')

        def battery(ax: plt.Axes) -> None:
            t = ser['power_t'] - _t0(ser)
            ax.plot(t, ser['battery_power'] * 1e-3)
            ax.set_ylabel('battery power [kW]')
        rows += [torque, steer, battery]
    if not rows:
        return None
    fig, axes = plt.subplots(len(rows), 1, figsize=(10.0, 2.2 * len(rows)), sharex=True)
    for ax, draw in zip(np.atleast_1d(axes), rows, strict=True):
        draw(ax)
        ax.grid(True, alpha=0.3)
    np.atleast_1d(axes)[-1].set_xlabel('time [s]')
    return _save(fig, folder, 'time_plots.png')


def _t0(series: dict) -> float:
    starts = [series[k][0] for k in ('odom_t', 'imu_t', 'power_t') if k in series
              and len(series[k])]
    return float(min(starts)) if starts else 0.0


def latency_histogram(s: Summary, folder: Path) -> str | None:
    """Histogram of the input-to-CAN latency (samples, else the window figures)."""
    ser = s.series
    if 'latency_ms' not in ser and 'latency_window' not in ser:
        return None
    fig, ax = plt.subplots(figsize=(6.5, 4.0))
    if 'latency_ms' in ser:
        ax.hist(ser['latency_ms'], bins=50)
        ax.set_ylabel('commands')
        ax.set_title('Input-to-CAN latency')
    else:
        w = ser['latency_window']
        for j, label in enumerate(('window p50', 'window p99', 'window max')):
            ax.hist(w[:, j], bins=30, alpha=0.6, label=label)
        ax.set_ylabel('can_bridge reports')
        ax.set_title('Input-to-CAN latency (moving-window figures)')
        ax.legend(fontsize=8)
    ax.set_xlabel('latency [ms]')
    ax.grid(True, alpha=0.3)
    return _save(fig, folder, 'latency_histogram.png')


def write_figures(summary: Summary, folder: Path) -> list[str]:
    """Write every figure the data allow into ``folder``; return their file names."""
    folder.mkdir(parents=True, exist_ok=True)
    names = []
    for make in (trajectory, speed_accel_cdf, power_cdf, friction_cdf, accel_error_cdf,
                 time_plots, latency_histogram):
        name = make(summary, folder)
        if name is not None:
            names.append(name)
    return names
