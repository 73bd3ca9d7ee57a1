"""The side-by-side table of issue 16: MPC at k = 1 vs the ideal MCA at the largest k that fits.

    .venv/bin/python scripts/mca_hall_table.py --hall 40x40 --out out/mca_hall

For each manoeuvre: the ideal MCA's largest scaling whose run keeps hall_margin_min_m >= 0
(bisection to 0.005), then both runs' keys; figures (trajectory in the hall, cue-error CDFs)
and table.md into --out; with --doc DIR the figures and the table also into DIR under the
names the wmds_mca README shows (src/wmds_mca/doc/mpc).

Beside the analyze keys, per row: the tilt perception count of the tilt in the earth frame
(``tilt_violations_earth_per_min``: the same count as ``tilt_rate_violations_per_min``,
on the tilt share rotated from DS into E by the base's yaw), and for the MPC the CPU time
of each QP solve (``MpcMca._solve``: building the QP and DAQP, ``time.thread_time``):
``mpc_solve_ms_median``, ``mpc_solve_ms_p99``; ``meets``: the MPC's row has
hall_margin_min_m >= 0 and every cue-error figure below the fitted ideal MCA's.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import shutil
import time
from typing import Any

import numpy as np
from wmds_bringup.commands.analyze import parse_hall, run_analysis, write_cueing_plots
from wmds_mca.core.mca import count_tilt_violations
from wmds_mca.core.mpc import MpcMca

ERROR_KEYS = ('cue_error_rms_mps2', 'cue_error_q90_mps2', 'cue_error_q99_mps2')
SOLVE_MS: list[float] = []


def _timed_solve(original: Any) -> Any:
    """Wrap MpcMca._solve: its CPU time per call into SOLVE_MS [ms]."""
    def solve(self: MpcMca, *args: Any) -> bool:
        start = time.thread_time()
        result = original(self, *args)
        SOLVE_MS.append((time.thread_time() - start) * 1e3)
        return bool(result)
    return solve


def earth_violations(a: Any) -> float:
    """The perception count on the tilt share in E (rotated from DS by the yaw) [1/min]."""
    c, s = np.cos(a.yaw), np.sin(a.yaw)
    tx, ty = a.tilt[:, 0], a.tilt[:, 1]
    return count_tilt_violations(c * tx - s * ty, s * tx + c * ty, a.dt).per_minute


def mpc_run(maneuver: str, scaling: float, duration: float, hall: tuple[float, float]
            ) -> tuple[Any, dict[str, float]]:
    """The MPC's analysis and its solve times."""
    SOLVE_MS.clear()
    a = run_analysis(maneuver, scaling=scaling, duration=duration, hall=hall, mca='mpc')
    times = np.array(SOLVE_MS)
    return a, {'mpc_solve_ms_median': float(np.median(times)),
               'mpc_solve_ms_p99': float(np.quantile(times, 0.99))}

KEYS = ('hall_margin_min_m', 'cue_error_rms_mps2', 'cue_error_q90_mps2', 'cue_error_q99_mps2',
        'tilt_rate_violations_per_min', 'displacement_max_m')


def fitted_ideal(maneuver: str, hall: tuple[float, float], duration: float
                 ) -> tuple[float, Any]:
    lo, hi = 0.01, 1.0
    top = run_analysis(maneuver, scaling=hi, duration=duration, hall=hall)
    if top.figures['hall_margin_min_m'] >= 0.0:
        return hi, top
    best = run_analysis(maneuver, scaling=lo, duration=duration, hall=hall)
    while hi - lo > 0.005:
        mid = 0.5 * (lo + hi)
        a = run_analysis(maneuver, scaling=mid, duration=duration, hall=hall)
        if a.figures['hall_margin_min_m'] >= 0.0:
            lo, best = mid, a
        else:
            hi = mid
    return lo, best


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument('--hall', type=parse_hall, default=(40.0, 40.0))
    parser.add_argument('--out', type=Path, default=Path('out/mca_hall'))
    parser.add_argument('--urban-duration', type=float, default=3600.0)
    parser.add_argument('--doc', type=Path, help='also copy the figures and table here')
    args = parser.parse_args()
    MpcMca._solve = _timed_solve(MpcMca._solve)  # type: ignore[method-assign]
    args.out.mkdir(parents=True, exist_ok=True)
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from wmds_bringup.core import metrics
    rows = []
    for maneuver, duration in (('t_junction', 30.0), ('t_junction_6', 30.0),
                               ('urban', args.urban_duration)):
        k_fit, ideal = fitted_ideal(maneuver, args.hall, duration)
        mpc, times = mpc_run(maneuver, 1.0, duration, args.hall)
        runs = [('ideal', ideal, {}), ('mpc', mpc, times)]

        def meets(a: Any) -> bool:
            return a.figures['hall_margin_min_m'] >= 0.0 and all(
                a.figures[q] < ideal.figures[q] for q in ERROR_KEYS)
        # where full scaling cannot beat the fitted ideal MCA on every error key, the MPC
        # at lower scalings too (the first that does, if any)
        for k in (0.8, 0.6):
            if meets(runs[-1][1]):
                break
            a, times = mpc_run(maneuver, k, duration, args.hall)
            runs.append((f'mpc k={k:g}', a, times))
        for name, a, times in runs:
            rows.append({'maneuver': maneuver, 'duration_s': duration, 'mca': name,
                         'scaling': a.scaling, **{k: a.figures.get(k) for k in KEYS},
                         'tilt_violations_earth_per_min': earth_violations(a),
                         'mpc_infeasible': a.extra.get('mpc_infeasible'), **times,
                         **({} if name == 'ideal' else {'meets': meets(a)})})
            folder = args.out / f"{maneuver}_{name.replace(' ', '_').replace('=', '')}"
            folder.mkdir(parents=True, exist_ok=True)
            write_cueing_plots(a, folder)
        fig, ax = plt.subplots(figsize=(6.5, 4.0))
        for name, a, _ in runs:
            xs, ps = metrics.cdf(a.cue_error)
            ax.plot(xs, ps, label=f"{name.split(' ')[0]}, k = {a.scaling:.3f}")
        ax.set_xlabel('|perceived specific force - a_V| [m/s²]')
        ax.set_ylabel('P(X ≤ x)')
        ax.set_title(f'Cue error, {maneuver}, hall {args.hall[0]:g} x {args.hall[1]:g} m')
        ax.grid(True, alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(args.out / f'cdf_cue_error_{maneuver}.png', dpi=100)
        plt.close(fig)
        print(maneuver, 'k_fit', k_fit, flush=True)
    (args.out / 'table.json').write_text(json.dumps(rows, indent=2) + '\n')
    lines = ['| manoeuvre | MCA | k | hall margin min [m] | cue error RMS / Q90 / Q99 [m/s²] | '
             'tilt violations DS / E [1/min] | displacement max [m] | infeasible solves | '
             'solve median / p99 [ms] | beats the fitted ideal |',
             '|---|---|---|---|---|---|---|---|---|---|']
    for r in rows:
        solve = ('-' if 'mpc_solve_ms_median' not in r else
                 f"{r['mpc_solve_ms_median']:.2f} / {r['mpc_solve_ms_p99']:.2f}")
        meets = '-' if 'meets' not in r else ('yes' if r['meets'] else 'no')
        lines.append(f"| {r['maneuver']} ({r['duration_s']:g} s) | {r['mca'].split(' ')[0]} | "
                     f"{r['scaling']:.3f} | "
                     f"{r['hall_margin_min_m']:.2f} | {r['cue_error_rms_mps2']:.3f} / "
                     f"{r['cue_error_q90_mps2']:.3f} / {r['cue_error_q99_mps2']:.3f} | "
                     f"{r['tilt_rate_violations_per_min']:.2f} / "
                     f"{r['tilt_violations_earth_per_min']:.2f} | "
                     f"{r['displacement_max_m']:.2f} | "
                     f"{'-' if r['mpc_infeasible'] is None else int(r['mpc_infeasible'])} | "
                     f'{solve} | {meets} |')
    (args.out / 'table.md').write_text('\n'.join(lines) + '\n')
    print('\n'.join(lines))
    if args.doc is not None:
        args.doc.mkdir(parents=True, exist_ok=True)
        for name in ('table.md', 'table.json'):
            shutil.copy(args.out / name, args.doc / name)
        for r in rows:
            if r['mca'] in ('ideal', 'mpc'):
                shutil.copy(args.out / f"{r['maneuver']}_{r['mca']}" / 'xy_hall.png',
                            args.doc / f"xy_hall_{r['maneuver']}_{r['mca']}.png")
        for maneuver in {r['maneuver'] for r in rows}:
            shutil.copy(args.out / f'cdf_cue_error_{maneuver}.png',
                        args.doc / f'cdf_cue_error_{maneuver}.png')


if __name__ == '__main__':
    main()
