"""The demo's report: ``report.json`` (every number) and ``report.md`` (the same, readable).

The report is ``created``, ``run_dir`` and ``scenarios`` (name -> ``analysis.analyse``'s
entry). An analysis without a ``SECTIONS`` / ``SUMMARIES`` entry is in the JSON only.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import json
from pathlib import Path
from typing import Any

__all__ = ['SECTIONS', 'SUMMARIES', 'figure_paths', 'fmt_pose', 'render_markdown', 'summary',
           'write']

Entry = dict[str, Any]


def fmt_pose(p: Sequence[float]) -> str:
    """``(x m, y m, theta rad)`` with 6 decimals."""
    return f'({p[0]:.6f} m, {p[1]:.6f} m, {p[2]:.6f} rad)'


def _pose_rows(name: str, entry: dict[str, Any]) -> list[str]:
    e = entry['error']
    return [f'| {name} | {fmt_pose(entry["measured"])} | {fmt_pose(entry["closed_form"])} | '
            f'{e["distance"]:.3e} m | {e["dtheta"]:.3e} rad |']


def _rel(path: str, root: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(root.resolve()))
    except ValueError:
        return path


def _locomotion_section(s: Entry) -> list[str]:
    tr = s['trajectory']
    lines = ['| pose | measured (bag) | closed form | position error | heading error |',
             '|---|---|---|---|---|']
    lines += _pose_rows('final (last /odom)', s['final_pose'])
    lines += ['', f'Trajectory: {tr["poses"]} /odom poses against `kinematics.pose_at` '
              f'(t = stamp - first /wheel_cmd stamp, {tr["t0_ns"]} ns): max position '
              f'error {tr["max_position_error_m"]:.3e} m, max heading error '
              f'{tr["max_heading_error_rad"]:.3e} rad; {s["at_rest_poses"]} poses '
              'after the last action.', '',
              'Closed-form poses at the action boundaries (`kinematics.simulate`):', '',
              '| k | x [m] | y [m] | theta [rad] |', '|---|---|---|---|']
    lines += [f'| {k} | {p[0]:.6f} | {p[1]:.6f} | {p[2]:.6f} |'
              for k, p in enumerate(s['boundary_poses'])]
    lines.append('')
    return lines


def _sensing_section(s: Entry) -> list[str]:
    lines = ['| pose in the global frame | measured (bag /tf) | closed form | '
             'position error | heading error |', '|---|---|---|---|---|']
    lines += _pose_rows('robot base_link', s['robot_pose'])
    lines += _pose_rows('laser', s['laser_pose'])
    lines.append('')
    c = s.get('cloud')
    if c:
        lines += [f'Cloud (frame `{c["frame_id"]}`): {c["points"]} points of '
                  f'{s["valid_beams"]} valid beams ({s["beams"]} in the scan); max '
                  f'|cloud - T_closed_form * scan| = {c["max_error_m"]:.3e} m.', '']
    return lines


def _m(value: float | None) -> str:
    return 'n/a' if value is None else f'{value:.3e} m'


def _survey_section(s: Entry) -> list[str]:
    v = s['survey']
    d, ratio, tr = v['distance'], v['ratio_linear_to_recorded'], v['trajectory']
    noise = v['noise']
    quiet = noise['range_noise_stddev'] == 0.0
    lines = [f'Clouds against the room `{v["room"]["name"]}` ({v["room"]["segments"]} '
             f'segments): every point\'s distance to the nearest segment; {v["clouds"]} clouds '
             f'of {v["scans"]} scans recorded (laser noise {noise["range_noise_stddev"]:g} m, '
             f'dropout {noise["dropout_probability"]:g}). Re-projected: the '
             f'{v["reprojected_scans"]} scans that have a recorded cloud, each beam through '
             "the bag's /tf and /tf_static at its own time, in float64.", '',
             '| cloud | points | max | p99 | mean |', '|---|---:|---:|---:|---:|']
    rows = (('as recorded (scan_to_world: arc interpolation, float32 points)', 'recorded'),
            ('re-projected, arc rule (constant twist)', 'arc'),
            ('re-projected, linear rule (tf2: chord + slerp)', 'linear'))
    for label, key in rows:
        e = d[key]
        lines.append(f'| {label} | {e["points"]} | {_m(e["max_m"])} | {_m(e["p99_m"])} | '
                     f'{_m(e["mean_m"])} |')
    times = ' / '.join('n/a' if ratio[k] is None else f'{ratio[k]:.1f}x'
                       for k in ('max_m', 'p99_m'))
    verdict = 'met' if v['goal_met'] else 'NOT met'
    lines += ['', f'The linear rule puts the points {times} (max / p99) farther from the walls '
              f'than the recorded cloud. Goal (noise off): every recorded point within '
              f'{v["goal_m"]:.0e} m of a segment: {verdict if quiet else "noise on, n/a"}.', '']
    t = v.get('truth')
    if t:
        lines += [f'Scans against the closed-form robot (`kinematics.pose_at` of the driven '
                  f'actions from the first /wheel_cmd stamp, {t["t0_ns"]} ns; every beam cast '
                  f'from the true laser pose at its time): max range error '
                  f'{_m(t["max_range_error_m"])}; {t["scans_off"]} of {t["scans"]} scans off by '
                  f'more than {v["goal_m"]:.0e} m, {t["scans_off_across_a_change"]} of them '
                  f'across a change of the wheel speeds ({t["scans_across_a_change"]} scans '
                  'are), where one interval between two pose samples '
                  f'({t["pose_sample_ns"] / 1e6:.1f} ms) holds two arcs; elsewhere max '
                  f'{_m(t["max_range_error_elsewhere_m"])}; {t["beams_unlike"]} beams '
                  'with a return in one and none in the other.', '']
    lines += [f'Trajectory ({tr["poses"]} /odom poses): inside the room: '
              f'{"yes" if tr["inside"] else "NO"}; closest to a segment: base '
              f'{tr["min_clearance_base_m"]:.3f} m, laser {tr["min_clearance_laser_m"]:.3f} m.',
              '']
    return lines


def _map_section(s: Entry) -> list[str]:
    m = s['map']
    c = m['config']
    verdict = 'met' if m['goals_met'] else 'NOT met'
    goals = ', '.join(f'{k} >= {v:g}' for k, v in m['goals'].items())
    lines = [f'Map (`/map`, the last of {m["maps"]}; {m["width"]} x {m["height"]} cells of '
             f'{m["resolution"]:g} m in `{m["frame_id"]}`; log-odds hit {c["hit"]:g}, miss '
             f'{c["miss"]:g}, clamp [{c["min_logodds"]:g}, {c["max_logodds"]:g}]) against the '
             f'room `{m["room"]}`. Precision: occupied cells within one cell of a segment. '
             'Recall: of the cells holding a true hit point (every beam of the '
             f'{m["scans_scored"]} scans ray-cast in the room from the laser\'s recorded pose '
             'at its time), the share marked occupied; also over every cell a segment crosses '
             'that the map observed, and with a one-cell tolerance.', '',
             '| map | precision | recall (hit cells) | recall (segment cells) | recall (one '
             'cell) |', '|---|---:|---:|---:|---:|',
             f'| recorded `/map` (laser noise off) | {m["precision"]:.4f} | '
             f'{m["recall_hits"]:.4f} | {m["recall"]:.4f} | {m["recall_one_cell"]:.4f} |']
    for key, e in m.get('rebuilt', {}).items():
        label = ('rebuilt offline from the bag, noise off' if key == 'noise_off' else
                 f'rebuilt offline, range noise {e["range_noise_stddev"]:g} m (seeded)')
        lines.append(f'| {label} | {e["precision"]:.4f} | {e["recall_hits"]:.4f} | '
                     f'{e["recall"]:.4f} | {e["recall_one_cell"]:.4f} |')
    lines += ['', f'Goals (noise off: {goals}): {verdict}.']
    off = m.get('rebuilt', {}).get('noise_off', {}).get('cells_differing')
    if off is not None:
        lines.append(f"The offline rebuild (the node's core on the bag's scans and links) "
                     f'differs from the recorded map in {off} cells.')
    return [*lines, '']


def _map_summary(name: str, s: Entry) -> list[str]:
    m = s['map']
    noisy = m.get('rebuilt', {}).get('noise')
    extra = (f'; with {noisy["range_noise_stddev"]:g} m noise (rebuilt) '
             f'{noisy["precision"]:.3f} / {noisy["recall_hits"]:.3f}') if noisy else ''
    return [f'{name}: map precision {m["precision"]:.3f}, recall {m["recall_hits"]:.3f} '
            f'(goals {"met" if m["goals_met"] else "NOT met"}){extra}']


def _locomotion_summary(name: str, s: Entry) -> list[str]:
    e = s['final_pose']['error']
    return [f'{name}: final pose {fmt_pose(s["final_pose"]["measured"])}, closed form '
            f'{fmt_pose(s["final_pose"]["closed_form"])}: error {e["distance"]:.2e} m, '
            f'{e["dtheta"]:.2e} rad']


def _sensing_summary(name: str, s: Entry) -> list[str]:
    if not s.get('cloud'):
        return []
    return [f'{name}: cloud of {s["cloud"]["points"]} points, max error vs closed form '
            f'{s["cloud"]["max_error_m"]:.2e} m']


def _survey_summary(name: str, s: Entry) -> list[str]:
    d = s['survey']['distance']
    ratio = s['survey']['ratio_linear_to_recorded']['max_m']
    times = '' if ratio is None else f' ({ratio:.1f}x)'
    return [f'{name}: clouds vs the room: max {d["recorded"]["max_m"]:.2e} m, p99 '
            f'{d["recorded"]["p99_m"]:.2e} m as recorded (arc); linear rule max '
            f'{d["linear"]["max_m"]:.2e} m{times}']


def _error_row(label: str, e: Entry) -> str:
    if not e.get('samples'):
        return f'| {label} | 0 | | | | | | |'
    return (f'| {label} | {e["samples"]} | {e["rms_m"]:.4f} | {e["max_m"]:.4f} | '
            f'{e["final_m"]:.4f} | {e["rms_deg"]:.3f} | {e["max_deg"]:.3f} | '
            f'{e["final_deg"]:.3f} |')


def _localization_section(s: Entry) -> list[str]:
    m = s['localization']
    g = m['goals']
    lines = [f'Localization against ground truth (`/ground_truth`, in `{m["map_frame"]}`): '
             f'the localized base is `{m["map_frame"]} -> {m["odom_frame"]}` (the localizer, '
             "on `/tf`, at each scan's stamp) composed with the odometry at that stamp; dead "
             'reckoning is the odometry alone (which starts at the truth).', '',
             '| estimate | samples | RMS m | worst m | final m | RMS deg | worst deg | '
             'final deg |', '|---|---:|---:|---:|---:|---:|---:|---:|',
             _error_row('localized, whole run', m['localized'])]
    if 'localized_after_settle' in m:
        lines.append(_error_row(f'localized, after {m["settle_s"]:g} s of driving',
                                m['localized_after_settle']))
    lines.append(_error_row('dead reckoning (odom)', m['dead_reckoning']))
    first = m['first_correction']
    lines += ['', f'First correction (after the start pose given off): '
              f'{first["position_m"]:.4f} m, {first["heading_deg"]:.3f} deg from the truth.',
              f'Goals: localized RMS <= {g["rms_m"]:g} m and {g["rms_deg"]:g} deg, worst <= '
              f'{g["max_m"]:g} m and {g["max_deg"]:g} deg, while dead reckoning drifts >= '
              f'{g["drift_m"]:g} m: {"met" if m["met"] else "NOT met"}.', '']
    return lines


def _localization_summary(name: str, s: Entry) -> list[str]:
    m = s['localization']
    loc, dr = m['localized'], m['dead_reckoning']
    if not loc.get('samples'):
        return [f'{name}: nothing localized']
    return [f'{name}: localized RMS {loc["rms_m"]:.4f} m {loc["rms_deg"]:.3f} deg, worst '
            f'{loc["max_m"]:.4f} m {loc["max_deg"]:.3f} deg; dead reckoning worst '
            f'{dr["max_m"]:.3f} m, final {dr["final_m"]:.3f} m '
            f'(goals {"met" if m["met"] else "NOT met"})']


SECTIONS: dict[str, Callable[[Entry], list[str]]] = {
    'localization': _localization_section, 'locomotion': _locomotion_section,
    'sensing': _sensing_section, 'survey': _survey_section, 'map': _map_section}
"""Markdown lines of each analysis's results, by analysis name."""
SUMMARIES: dict[str, Callable[[str, Entry], list[str]]] = {
    'localization': _localization_summary, 'locomotion': _locomotion_summary,
    'sensing': _sensing_summary, 'survey': _survey_summary, 'map': _map_summary}
"""The lines the demo prints at the end for each analysis (scenario name, entry)."""


def render_markdown(report: dict[str, Any], run_dir: Path) -> str:
    """``report.md`` from the report dictionary (every number from the bags)."""
    lines = [f'# planar_robot lab run {report["created"]}', '',
             f'Run folder: `{run_dir}`. Every number below was read back from the bags '
             "(the package's bag reader, decoded with rosbags' Jazzy types), not taken from "
             'the running nodes.', '']
    for name, s in report['scenarios'].items():
        lines += [f'## {name}', '', s['description'] + '.', '',
                  f'- bag: `{_rel(s["bag"], run_dir)}` ({sum(s["counts"].values())} messages, '
                  f'{s["duration_s"]:.2f} s; ROS_DOMAIN_ID {s["domain_id"]}; '
                  f'ran in {s["wall_s"]:.1f} s wall time)',
                  f'- clock: `sim_clock` at real_time_factor {s["real_time_factor"]:g}: '
                  f'{s["sim_s"]:.2f} s of sim time in {s["wall_s"]:.2f} s of wall time'
                  + (f'; the drive (the clock from the first to the last wheel command '
                     f'stamp) took {s["drive_wall_s"]:.3f} s of wall time'
                     if s.get('drive_wall_s') is not None else ''),
                  f'- logs: `{_rel(s["logs"], run_dir)}`']
        if 'actions_file' in s:
            lines.append(f'- actions: `{_rel(s["actions_file"], run_dir)}` '
                         f'(speedup {s["speedup"]:g}x)')
        lines.append('')
        robots = s.get('robots', {})
        if not robots:
            lines += _analysis_sections(s, s.get('analyses', ()))
        for robot, r in robots.items():
            actions = ('' if 'actions_file' not in r else
                       '; the actions mirrored (wheels swapped)' if r['mirrored'] else
                       '; the actions')
            lines += [f'### {robot}', '', f'Namespace `{r["namespace"]}`, frames '
                      f'`{r["frame_prefix"]}*`, starting at {fmt_pose(r["initial_pose"])}'
                      f'{actions}.', '']
            lines += [f'- {what}: `{_rel(r[key], run_dir)}`'
                      for what, key in (('parameters', 'params_file'),
                                        ('actions', 'actions_file')) if key in r]
            lines.append('')
            lines += _analysis_sections(r, s.get('analyses', ()))
        lines += ['| topic | type | messages |', '|---|---|---:|']
        lines += [f'| `{t}` | `{s["types"][t]}` | {n} |' for t, n in s['counts'].items()]
        lines += ['', 'Figures:', '']
        lines += [f'- {fig}: `{_rel(p, run_dir)}`' for fig, p in s['figures'].items()]
        for robot, r in robots.items():
            lines += [f'- {robot} {fig}: `{_rel(p, run_dir)}`' for fig, p in r['figures'].items()]
        lines.append('')
    bag = next(iter(report['scenarios'].values()))['bag']
    lines += ['## Look at the bags', '',
              f'- `bag_info {bag}` (after `source setup.bash`), or `ros2 bag info {bag}` on a '
              'ROS install; `bag_play` / `ros2 bag play` publish it again',
              f'- `plot_bag {bag} -o <folder>` renders these figures again',
              '- Foxglove: open the `.mcap` file inside a bag folder', '']
    return '\n'.join(lines)


def _analysis_sections(entry: Entry, analyses: Sequence[str]) -> list[str]:
    """The markdown of each of ``analyses`` of ``entry`` (a scenario's, or one robot's)."""
    return [line for a in analyses if a in SECTIONS for line in SECTIONS[a](entry)]


def summary(report: dict[str, Any]) -> list[str]:
    """The lines the demo prints at the end (per robot: ``<scenario>/<robot>``), then the bag."""
    lines: list[str] = []
    for name, s in report['scenarios'].items():
        entries = {f'{name}/{robot}': r for robot, r in s.get('robots', {}).items()} or {name: s}
        for label, entry in entries.items():
            for analysis in s.get('analyses', ()):
                if analysis in SUMMARIES:
                    lines += SUMMARIES[analysis](label, entry)
        drive = (f', drive {s["drive_wall_s"]:.3f} s' if s.get('drive_wall_s') is not None
                 else '')
        lines.append(f'{name}: {s["sim_s"]:.2f} s of sim time in {s["wall_s"]:.2f} s of wall '
                     f'time (real_time_factor {s["real_time_factor"]:g}{drive}); '
                     f'bag {s["bag"]}')
    return lines


def figure_paths(report: dict[str, Any]) -> list[str]:
    """Every figure file of the report (each robot's too), sorted, once each."""
    return sorted({path for s in report['scenarios'].values()
                   for entry in (s, *s.get('robots', {}).values())
                   for path in entry['figures'].values()})


def write(report: dict[str, Any], run_dir: Path) -> tuple[Path, Path]:
    """Write ``report.json`` and ``report.md`` into ``run_dir``; their paths."""
    json_path, md_path = run_dir / 'report.json', run_dir / 'report.md'
    json_path.write_text(json.dumps(report, indent=2) + '\n', encoding='utf-8')
    md_path.write_text(render_markdown(report, run_dir), encoding='utf-8')
    return json_path, md_path
