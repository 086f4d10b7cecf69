"""The paper's published rows, copied from shared/paper/control-itra.tex
(source: the table's \\label). Never computed here; shown beside ours."""

PAPER = "control-itra.tex"

# Tables 1 and 2: ADE, minADE, FDE, minFDE, miss, MFD, collision, waypoint reach, target speed reach
_T12_COLS = ["ADE", "minADE", "FDE", "minFDE", "miss_rate", "MFD", "collision_rate",
             "waypoint_reach_rate", "target_speed_reach_rate"]


def _rows(rows):
    return [{"model": m, "cond": c, **dict(zip(_T12_COLS, v))} for m, c, v in rows]


TABLE1 = {"source": f"{PAPER}, \\label{{tab:stats_loc}} (4 s)", "rows": _rows([
    ("ITRA", "-", [0.93, 0.44, 2.46, 1.07, 0.14, 6.59, 0.01, 0.73, 0.83]),
    ("Control-ITRA (Last Timestep)", "-", [0.95, 0.46, 2.52, 1.10, 0.14, 6.51, 0.01, 0.75, 0.81]),
    ("Control-ITRA (Last Timestep)", "W", [0.30, 0.28, 0.42, 0.34, 0.006, 0.18, 0.001, 0.99, 0.96]),
    ("Control-ITRA (Last Timestep)", "TS", [0.71, 0.54, 1.75, 1.17, 0.18, 2.08, 0.003, 0.84, 0.91]),
    ("Control-ITRA (Last Timestep)", "W/TS", [0.28, 0.26, 0.39, 0.31, 0.004, 0.18, 0.001, 0.99, 0.99]),
    ("Control-ITRA", "-", [0.96, 0.47, 2.60, 1.12, 0.14, 6.48, 0.01, 0.74, 0.82]),
    ("Control-ITRA", "W", [0.63, 0.32, 1.32, 0.54, 0.07, 3.73, 0.005, 0.80, 0.89]),
    ("Control-ITRA", "TS", [0.75, 0.41, 1.89, 0.93, 0.11, 4.35, 0.003, 0.80, 0.88]),
    ("Control-ITRA", "W/TS", [0.50, 0.28, 0.96, 0.44, 0.04, 2.15, 0.001, 0.89, 0.95]),
])}

TABLE2 = {"source": f"{PAPER}, \\label{{tab:stats_loc_8s}} (8 s)", "rows": _rows([
    ("ITRA", "-", [3.21, 1.44, 8.63, 3.44, 0.45, 20.29, 0.04, 0.61, 0.78]),
    ("Control-ITRA (Last Timestep)", "-", [3.14, 1.82, 8.58, 4.47, 0.50, 14.53, 0.04, 0.61, 0.79]),
    ("Control-ITRA (Last Timestep)", "W", [7.45, 6.86, 12.83, 10.71, 0.73, 5.54, 0.29, 0.96, 0.93]),
    ("Control-ITRA (Last Timestep)", "TS", [3.23, 2.41, 8.02, 5.41, 0.58, 8.08, 0.04, 0.62, 0.93]),
    ("Control-ITRA (Last Timestep)", "W/TS", [7.45, 6.87, 11.86, 9.80, 0.71, 5.50, 0.28, 0.96, 0.95]),
    ("Control-ITRA", "-", [3.46, 1.58, 9.46, 3.79, 0.49, 21.02, 0.04, 0.62, 0.79]),
    ("Control-ITRA", "W", [2.18, 1.11, 3.61, 1.28, 0.44, 8.55, 0.03, 0.77, 0.90]),
    ("Control-ITRA", "TS", [2.87, 1.50, 6.93, 3.24, 0.42, 6.93, 0.03, 0.69, 0.93]),
    ("Control-ITRA", "W/TS", [2.06, 1.21, 3.21, 1.43, 0.41, 5.48, 0.02, 0.84, 0.94]),
])}

_T34_COLS = ["collision_rate", "off_road_rate", "traffic_light_violation_rate", "avg_waypoints",
             "avg_episode_length", "avg_return"]


def _rows34(rows):
    return [{"model": m, "cond": c, **dict(zip(_T34_COLS, v))} for m, c, v in rows]


TABLE3 = {"source": f"{PAPER}, \\label{{tab:ood_single}}", "rows": _rows34([
    ("SAC", "Waypoints", [0.0, 0.29, 0.15, 3.64, 118.32, 143.96]),
    ("PPO", "Waypoints", [0.0, 0.74, 0.10, 1.32, 71.58, 78.71]),
    ("TD3", "Waypoints", [0.0, 0.99, 0.02, 0.24, 12.50, 4.06]),
    ("A2C", "Waypoints", [0.0, 0.98, 0.01, 0.19, 16.12, 6.31]),
    ("Control-ITRA", "-", [0.0, 0.08, 0.21, 2.06, 170.79, 297.98]),
    ("Control-ITRA", "Waypoints", [0.0, 0.20, 0.17, 4.54, 162.58, 533.02]),
])}

TABLE4 = {"source": f"{PAPER}, \\label{{tab:ood_multi}}", "rows": _rows34([
    ("SAC", "Waypoints", [0.34, 0.27, 0.14, 2.34, 108.93, 105.17]),
    ("PPO", "Waypoints", [0.24, 0.62, 0.15, 1.15, 59.42, 51.24]),
    ("TD3", "Waypoints", [0.11, 0.91, 0.01, 0.20, 10.68, 4.89]),
    ("A2C", "Waypoints", [0.14, 0.84, 0.02, 0.28, 13.22, 7.11]),
    ("Control-ITRA", "-", [0.21, 0.11, 0.10, 1.25, 142.47, 182.46]),
    ("Control-ITRA", "Waypoints", [0.11, 0.02, 0.09, 2.75, 167.45, 317.53]),
])}

# Table 5: (km/h, traffic, condition given) -> collision, off-road, light violation, reach %
# (collision "-" in the single-agent rows is None)
TABLE5 = {"source": f"{PAPER}, \\label{{tab:ood_speed}}", "rows": [
    {"target_kmh": k, "traffic": tr, "given": g, "collision_rate": c, "off_road_rate": o,
     "traffic_light_violation_rate": l, "target_speed_reach_pct": p}
    for k, tr, g, c, o, l, p in [
        (0, "single", "No", None, 0.08, 0.21, 29.8), (0, "single", "Yes", None, 0.14, 0.11, 84.3),
        (0, "multi", "No", 0.21, 0.11, 0.10, 39.6), (0, "multi", "Yes", 0.18, 0.16, 0.06, 76.3),
        (20, "single", "No", None, 0.09, 0.21, 71.5), (20, "single", "Yes", None, 0.10, 0.17, 79.8),
        (20, "multi", "No", 0.23, 0.10, 0.10, 68.0), (20, "multi", "Yes", 0.23, 0.12, 0.12, 72.6),
        (35, "single", "No", None, 0.10, 0.21, 36.8), (35, "single", "Yes", None, 0.09, 0.31, 65.5),
        (35, "multi", "No", 0.21, 0.11, 0.11, 28.5), (35, "multi", "Yes", 0.35, 0.09, 0.19, 46.8),
        (55, "single", "No", None, 0.10, 0.22, 6.0), (55, "single", "Yes", None, 0.07, 0.45, 32.0),
        (55, "multi", "No", 0.22, 0.09, 0.13, 4.0), (55, "multi", "Yes", 0.40, 0.08, 0.23, 21.8),
        (70, "single", "No", None, 0.09, 0.22, 1.0), (70, "single", "Yes", None, 0.05, 0.41, 5.0),
        (70, "multi", "No", 0.21, 0.12, 0.11, 0.3), (70, "multi", "Yes", 0.37, 0.09, 0.23, 2.5),
        (90, "single", "No", None, 0.11, 0.23, 0.0), (90, "single", "Yes", None, 0.03, 0.37, 0.6),
        (90, "multi", "No", 0.22, 0.09, 0.10, 0.0), (90, "multi", "Yes", 0.40, 0.11, 0.19, 0.6),
        (110, "single", "No", None, 0.08, 0.19, 0.0), (110, "single", "Yes", None, 0.05, 0.35, 0.3),
        (110, "multi", "No", 0.22, 0.11, 0.09, 0.0), (110, "multi", "Yes", 0.41, 0.12, 0.17, 0.1),
    ]]}
