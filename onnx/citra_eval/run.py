"""Orchestration: jobs in worker processes, raw results, tables.

Raw results go to <out>/raw/*.json (aggregates and compact per-episode
records, small); tables to <out>/table*.md and .json.
"""
from __future__ import annotations

import json
import multiprocessing as mp
import os
import platform
import time
from pathlib import Path

import numpy as np

from . import indist, ood, published
from .metrics import mean_and_se

ONNX = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ONNX / "eval"
MODELS_DIR = ONNX / "models"
MODEL_FILES = {"itra": "itra.onnx", "control_itra_last_timestep": "control_itra_last_timestep.onnx",
               "control_itra": "control_itra.onnx"}
SPEED_BINS = np.arange(0.0, 40.5, 0.5)


def log(*a):
    print(time.strftime("%H:%M:%S"), *a, flush=True)


def _pool_map(fn, jobs, procs):
    if procs <= 1:
        for j in jobs:
            yield fn(j)
        return
    ctx = mp.get_context("spawn")
    with ctx.Pool(procs) as pool:
        yield from pool.imap_unordered(fn, jobs)


def _write_json(path, obj):
    """Indented JSON with lists of scalars kept on one line (small, diffable)."""
    import re
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(obj, indent=1, default=_jsonable)
    text = re.sub(r"\[\s*([^\[\]{}]*?)\s*\]", lambda m: "[" + re.sub(r"\s*\n\s*", " ", m.group(1)) + "]", text)
    path.write_text(text + "\n")


def _jsonable(o):
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.bool_,)):
        return bool(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o))


def model_meta(path):
    from . import capi
    lib = capi.Citra()
    m = lib.load_model(path)
    st = os.stat(path)
    return {"path": str(Path(path).resolve().relative_to(ONNX.parent)) if str(Path(path).resolve()).startswith(str(ONNX.parent)) else str(path),
            "variant": m.variant, "bytes": st.st_size, "mtime": time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(st.st_mtime)),
            "library_version": lib.version()}


def resolve_models(names, override=None):
    out = {}
    for n in names:
        p = Path(override) if override else MODELS_DIR / MODEL_FILES[n]
        if p.exists():
            out[n] = p
        else:
            log(f"model {n}: {p} not found, skipped")
    return out


# --- in-distribution ------------------------------------------------------------

def run_indist(names, out: Path, segments=200, samples=6, procs=1, seed=0, override=None, data_root=None):
    from citra_data.loader import DEFAULT_ROOT
    root = Path(data_root or DEFAULT_ROOT)
    models = resolve_models(names, override)
    refs = indist.select_segments(root, segments, seed=seed)
    _write_json(out / "raw" / "indist_segments.json", {"split": "val", "selection": f"numpy default_rng({seed}).choice over all (shard, index) of the val split, sorted, without replacement",
                                                       "count": len(refs), "segments": [list(r) for r in refs]})
    t0 = time.time()
    jobs = indist.make_jobs(models, refs, samples, root, parts=max(1, 2 * procs), include_data=False)
    acc = {name: {"res": {}, "speeds": [], "gts": [], "errors": [], "seconds": 0.0} for name in models}
    for r in _pool_map(indist.run_job, jobs, procs):     # one pool for all models (load balance)
        a = acc[r["model"]]
        a["errors"] += [f"{r['cond']} T={max(r['per_seg'])}: {e}" for e in r["errors"]]
        a["seconds"] += r["seconds"]
        for H, ps in r["per_seg"].items():
            a["res"].setdefault((r["cond"], H), []).extend(ps)
        if r["speeds"] is not None:
            a["speeds"].append(r["speeds"])
            a["gts"].append(r["gt_speeds"])
        log(f"indist {r['model']} {r['cond']} T={max(r['per_seg'])} part {r['part']}: "
            f"{len(r['per_seg'][max(r['per_seg'])])} segments in {r['seconds']:.0f} s")
    for name, path in models.items():
        a = acc[name]
        obj = {"model": name, "model_meta": model_meta(path), "segments": len(refs), "samples": samples, "seed": seed,
               "cpu_seconds_in_workers": a["seconds"], "wall_seconds_all_models": time.time() - t0, "processes": procs,
               "errors": a["errors"], "environment": environment(),
               "results": {f"{c}|{H // 10}s": indist.aggregate(v) for (c, H), v in sorted(a["res"].items())},
               "speed_hist_bins": SPEED_BINS,
               "speed_hist_rollout_8s": np.histogram(np.concatenate(a["speeds"]), SPEED_BINS)[0] if a["speeds"] else None,
               "speed_hist_data_8s": np.histogram(np.concatenate(a["gts"]), SPEED_BINS)[0] if a["gts"] else None}
        _write_json(out / "raw" / f"indist_{name}.json", obj)
        log(f"indist {name}: {a['seconds']:.0f} s of worker time")
    # the recorded data itself (ego replayed): the floor of the infraction metrics
    jobs = [j for j in indist.make_jobs({}, refs, 1, root, parts=max(1, 2 * procs), include_data=True)]
    res = {}
    for r in _pool_map(indist.run_job, jobs, procs):
        for H, ps in r["per_seg"].items():
            res.setdefault(H, []).extend(ps)
    _write_json(out / "raw" / "indist_data.json", {"model": "data", "segments": len(refs),
                                                  "results": {f"-|{H // 10}s": indist.aggregate(v) for H, v in res.items()}})
    write_indist_tables(out)


T12_COLS = [("ADE", "ADE"), ("minADE", "minADE"), ("FDE", "FDE"), ("minFDE", "minFDE"), ("miss_rate", "Miss"),
            ("MFD", "MFD"), ("collision_rate", "Coll."), ("waypoint_reach_rate", "WP reach"),
            ("target_speed_reach_rate", "TS reach"), ("off_road_rate", "Off-road"), ("collision_sync_rate", "Coll. (sync)")]


def _fmt(v, nd=2):
    if v is None:
        return "-"
    if isinstance(v, float) and (v != v):
        return "n/a"
    if isinstance(v, (int, np.integer)):
        return str(v)
    return f"{v:.{nd}f}" if abs(v) >= 0.1 or v == 0 else f"{v:.3f}"


def write_indist_tables(out: Path):
    raw = {}
    for f in sorted((out / "raw").glob("indist_*.json")):
        if f.name == "indist_segments.json":
            continue
        d = json.loads(f.read_text())
        raw[d["model"]] = d
    for H, pub, fname, title in [(4, published.TABLE1, "table1_indist_4s", "Table 1 (4 s)"),
                                 (8, published.TABLE2, "table2_indist_8s", "Table 2 (8 s)")]:
        rows = []
        for name in ["data", "itra", "control_itra_last_timestep", "control_itra", "fixture"]:
            if name not in raw:
                continue
            for cond in ["-", "W", "TS", "W/TS"]:
                r = raw[name]["results"].get(f"{cond}|{H}s")
                if r is None:
                    continue
                rows.append({"model": indist.MODEL_LABELS.get(name, name), "model_key": name, "cond": cond, **r})
        seg = next((d["segments"] for d in raw.values() if d.get("segments")), None)
        smp = next((d.get("samples") for k, d in raw.items() if k != "data"), None)
        md = [f"### {title}: ours (libcitra {next((d['model_meta']['library_version'] for d in raw.values() if 'model_meta' in d), '?')}, "
              f"{seg} validation segments, {smp} samples each)", "",
              "| Model | Cond. | " + " | ".join(c[1] for c in T12_COLS) + " |",
              "|---|---|" + "---:|" * len(T12_COLS)]
        for r in rows:
            cells = []
            for k, _ in T12_COLS:
                v = r.get(k)
                se = r.get(k + "_se")
                cells.append(_fmt(v) + (f" ± {_fmt(se)}" if (se and k in ("ADE", "FDE")) else ""))
            md.append(f"| {r['model']} | {r['cond']} | " + " | ".join(cells) + " |")
        md += ["", f"Moving egos only (recorded path over the horizon > {indist.MOVING_PATH_M:.0f} m; "
               f"{next((r['moving']['segments'] for r in rows if 'moving' in r), 0)} of {seg} segments; the data has many standing egos):", "",
               "| Model | Cond. | ADE | minADE | FDE | minFDE | Miss | MFD | Coll. | WP reach | TS reach | Off-road |",
               "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for r in rows:
            mvr = r.get("moving")
            if mvr:
                md.append(f"| {r['model']} | {r['cond']} | " + " | ".join(_fmt(mvr.get(k)) for k, _ in T12_COLS[:10]) + " |")
        md += ["", f"Rates are over samples ({smp} per segment; the replay row has one). "
               "± is one standard error over segments. "
               "Coll. is the library's check (ego at t against the others at t-1, see EVAL.md); Coll. (sync) our box test at equal times. "
               "WP / TS reach: within 2 m of the horizon's last recorded ego position / within 1 m/s of its last recorded speed at some step, "
               "for every row (also the unconditioned ones, as the paper does).", "",
               f"### {title}: published (source: {pub['source']})", "",
               "| Model | Cond. | ADE | minADE | FDE | minFDE | Miss | MFD | Coll. | WP reach | TS reach |",
               "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for r in pub["rows"]:
            md.append(f"| {r['model']} | {r['cond']} | " + " | ".join(_fmt(r[k], 3 if r[k] < 0.1 else 2) for k, _ in T12_COLS[:9]) + " |")
        (out / f"{fname}.md").write_text("\n".join(md) + "\n")
        _write_json(out / f"{fname}.json", {"horizon_s": H, "ours": rows, "published": pub,
                                            "model_meta": {k: d.get("model_meta") for k, d in raw.items()}})
    log(f"wrote {out}/table1_indist_4s.md, table2_indist_8s.md")
    update_eval_md(out)


# --- out of domain --------------------------------------------------------------------

def _compact(ep):
    reach = [ood.ts_reached(ep, k / 3.6) for k in ood.TARGET_SPEEDS_KMH]
    return {"case": ep["case"], "init": ep["init"], "sample": ep["sample"], "cond": ep["cond"],
            "ts_kmh": None if ep["target_speed"] is None else round(ep["target_speed"] * 3.6),
            "steps": ep["steps"], "term": ep["termination"], "wps": ep["waypoints_reached"],
            "ret": round(ep["return"], 2), "ret05": round(ep["return_cutoff_0.5"], 2), "agents": ep["agents"],
            "ts_reach_mask": sum(int(x) << j for j, x in enumerate(reach)), "vmax": round(float(ep["speeds"].max()), 2),
            "vmean": round(float(ep["speeds"].mean()), 2)}


def _expand(c):
    e = {"case": c["case"], "init": c["init"], "cond": c["cond"], "steps": c["steps"], "termination": c["term"],
         "collision": c["term"] == "collision", "off_road": c["term"] == "off_road", "red_light": c["term"] == "red_light",
         "waypoints_reached": c["wps"], "return": c["ret"], "return_cutoff_0.5": c["ret05"], "agents": c["agents"]}
    return e


MAP_SUFFIX = {"net": "", "lanelet2": "_lanelet2"}     # raw and table file names per map source
MAP_LABEL = {"net": "our SUMO nets of the CARLA towns", "lanelet2": "torchdrivesim's Lanelet2 maps"}


def run_ood(kind, modes, out: Path, inits=20, samples=4, procs=1, seed=0, override=None, traffic_radius=50.0,
            speeds_kmh=None, maps_root=None, maps="net"):
    """kind "waypoints": conditions "-" and "W" (Tables 3-4); kind "speeds":
    TS at every target speed (Table 5; its "No" rows reuse the "-" episodes
    of the waypoint run). maps: "net" (our SUMO nets) or "lanelet2"
    (torchdrivesim's files, TorchDriveEnv's initialisation: ood.py)."""
    from citra_data.loader import DEFAULT_ROOT
    maps_root = Path(maps_root or Path(DEFAULT_ROOT) / "maps")
    models = resolve_models(["control_itra"], override)
    if not models:
        log("no control_itra model: OOD skipped")
        return
    path = models["control_itra"]
    whl = ood.fetch_wheel()
    cases = ood.load_cases(whl)
    if kind == "waypoints":
        conds = [("-", None), ("W", None)]
    else:
        conds = [("TS", k / 3.6) for k in (speeds_kmh or ood.TARGET_SPEEDS_KMH)]
    for mode in modes:
        t0 = time.time()
        multi = mode == "multi"
        jobs = []
        for c in range(len(cases["locations"])):
            ids = list(range(inits))
            nparts = 2 if procs > 1 else 1
            for p in range(nparts):
                jobs.append({"model_path": str(path), "wheel": str(whl), "maps_root": str(maps_root), "maps": maps, "multi": multi,
                             "case": c, "inits": ids[p::nparts], "samples": samples, "conds": conds, "seed": seed,
                             "traffic_radius": traffic_radius})
        eps, checks, errors = [], [], []
        for r in _pool_map(ood.run_job, jobs, procs):
            errors += r["errors"]
            eps += [_compact(e) for e in r["episodes"]]
            checks += r["checks"]
            log(f"ood {kind} {mode} case {r['job']['case']} inits {r['job']['inits'][:3]}..: {len(r['episodes'])} episodes in {r['seconds']:.0f} s")
        eps.sort(key=lambda e: (e["cond"], e["ts_kmh"] or 0, e["case"], e["init"], e["sample"]))
        checks.sort(key=lambda c: (c["case"], c["init"]))
        obj = {"kind": kind, "mode": mode, "maps": maps, "model_meta": model_meta(path), "torchdriveenv": ood.TDE_VERSION,
               "inits_per_case": inits, "samples": samples, "seed": seed, "traffic_radius_m": traffic_radius if multi else None,
               "seconds": time.time() - t0, "processes": procs, "errors": errors, "environment": environment(),
               "start_checks": {"ego_start_off_road": sum(c["ego_start_off_road"] for c in checks), "inits": len(checks),
                                "traffic_dropped": sum(c["traffic_dropped"] for c in checks),
                                "agents_mean": float(np.mean([c["agents"] for c in checks]))},
               "episode_columns": _columns(eps)}
        _write_json(out / "raw" / f"ood_{kind}_{mode}{MAP_SUFFIX[maps]}.json", obj)
        log(f"ood {kind} {mode}: {len(eps)} episodes in {time.time() - t0:.0f} s")
    write_ood_tables(out)


T34_COLS = [("collision_rate", "Collision"), ("off_road_rate", "Off-road"), ("traffic_light_violation_rate", "Light viol."),
            ("avg_waypoints", "Avg. WPs"), ("avg_episode_length", "Avg. ep. length"), ("avg_return", "Avg. return")]


def _columns(rows):
    """A list of same-keyed dicts as one dict of lists (compact JSON)."""
    keys = list(rows[0]) if rows else []
    return {k: [r[k] for r in rows] for k in keys}


def _load(out, name):
    p = out / "raw" / name
    if not p.exists():
        return None
    d = json.loads(p.read_text())
    if "episode_columns" in d:
        cols = d.pop("episode_columns")
        d["episodes"] = [dict(zip(cols, vals)) for vals in zip(*cols.values())]
    for e in d.get("episodes", []):                 # bit j: reached TARGET_SPEEDS_KMH[j]
        if "ts_reach" in e:
            e["ts_reach_mask"] = sum(int(x) << j for j, x in enumerate(e.pop("ts_reach")))
    return d


def compact_raw(out: Path):
    """Rewrites the OOD raw files in the current compact format."""
    for f in sorted((out / "raw").glob("ood_*.json")):
        d = _load(out, f.name)
        eps = d.pop("episodes")
        d["episode_columns"] = _columns(eps)
        _write_json(f, d)


def write_ood_tables(out: Path):
    for maps, suffix in MAP_SUFFIX.items():
        _write_ood_tables(out, maps, suffix)
    write_speed_table(out)
    update_eval_md(out)


def _write_ood_tables(out: Path, maps, suffix):
    for mode, pub, fname, title in [("single", published.TABLE3, "table3_ood_single", "Table 3 (single-agent)"),
                                    ("multi", published.TABLE4, "table4_ood_multi", "Table 4 (multi-agent)")]:
        d = _load(out, f"ood_waypoints_{mode}{suffix}.json")
        if d is None:
            continue
        fname, title = fname + suffix, f"{title}, {MAP_LABEL[maps]}"
        eps = [_expand(e) for e in d["episodes"]]
        rows = []
        for cond, label in [("-", "-"), ("W", "Waypoints")]:
            sel = [e for e in eps if e["cond"] == cond]
            s = ood.summarise(sel)
            per_case = {ood.CASE_NAMES[c]: ood.summarise([e for e in sel if e["case"] == c]) for c in range(5)}
            rows.append({"model": "Control-ITRA (ours, libcitra)", "cond": label, **s, "per_case": per_case})
        chk = d["start_checks"]
        md = [f"### {title}: ours ({d['inits_per_case']} initialisations x {d['samples']} samples x 5 cases = "
              f"{rows[0]['episodes']} episodes per row; model {d['model_meta']['path']})", "",
              "| Model | Condition | " + " | ".join(c[1] for c in T34_COLS) + " | Return (cutoff 0.5 m) |",
              "|---|---|" + "---:|" * (len(T34_COLS) + 1)]
        for r in rows:
            md.append(f"| {r['model']} | {r['cond']} | " + " | ".join(_fmt(r[k]) for k, _ in T34_COLS) + f" | {_fmt(r['avg_return_cutoff_0.5'])} |")
        md += ["", f"Start check: {chk['ego_start_off_road']} of {chk['inits']} ego starts off road in the map"
               + (f"; {chk['traffic_dropped']} snapshot agents dropped (off road or overlapping at the start); "
                  f"{chk['agents_mean']:.1f} agents per scene on average (ego included)" if mode == "multi" else "") + ".", "",
               "Per case (condition: Waypoints):", "",
               "| Case | Collision | Off-road | Light viol. | Avg. WPs | Avg. ep. length | Avg. return |", "|---|---:|---:|---:|---:|---:|---:|"]
        for cname, s in rows[1]["per_case"].items():
            md.append(f"| {cname} | " + " | ".join(_fmt(s[k]) for k, _ in T34_COLS) + " |")
        md += ["", f"### {title}: published (source: {pub['source']})", "",
               "| Model | Condition | " + " | ".join(c[1] for c in T34_COLS) + " |", "|---|---|" + "---:|" * len(T34_COLS)]
        for r in pub["rows"]:
            md.append(f"| {r['model']} | {r['cond']} | " + " | ".join(_fmt(r[k]) for k, _ in T34_COLS) + " |")
        (out / f"{fname}.md").write_text("\n".join(md) + "\n")
        _write_json(out / f"{fname}.json", {"ours": rows, "published": pub, "setup": {k: v for k, v in d.items() if k != "episodes"}})
        log(f"wrote {out}/{fname}.md")


def write_speed_table(out: Path):
    rows = []
    setups = {}
    for mode in ["single", "multi"]:
        base = _load(out, f"ood_waypoints_{mode}.json")
        sp = _load(out, f"ood_speeds_{mode}.json")
        if base is None and sp is None:
            continue
        setups[mode] = {"no": {k: v for k, v in (base or {}).items() if k != "episodes"},
                        "yes": {k: v for k, v in (sp or {}).items() if k != "episodes"}}
        for j, kmh in enumerate(ood.TARGET_SPEEDS_KMH):
            for given, src, filt in [("No", base, lambda e: e["cond"] == "-"),
                                     ("Yes", sp, lambda e, k=kmh: e["cond"] == "TS" and e["ts_kmh"] == k)]:
                if src is None:
                    continue
                sel = [e for e in src["episodes"] if filt(e)]
                if not sel:
                    continue
                ex = [_expand(e) for e in sel]
                s = ood.summarise(ex)
                reach = mean_and_se([(e["ts_reach_mask"] >> j) & 1 for e in sel])
                rows.append({"target_kmh": kmh, "traffic": mode, "given": given,
                             "collision_rate": s["collision_rate"] if mode == "multi" else None,
                             "off_road_rate": s["off_road_rate"], "traffic_light_violation_rate": s["traffic_light_violation_rate"],
                             "target_speed_reach_pct": 100 * reach[0], "target_speed_reach_pct_se": 100 * reach[1],
                             "avg_episode_length": s["avg_episode_length"], "episodes": s["episodes"]})
    if not rows:
        return
    pub = {(r["target_kmh"], r["traffic"], r["given"]): r for r in published.TABLE5["rows"]}
    md = ["### Table 5 (target speeds, unseen CARLA towns): ours beside the published values", "",
          f"Ours: Control-ITRA through libcitra; published: {published.TABLE5['source']} (in brackets).", "",
          "| Target (km/h) | Traffic | Condition | Collision | Off-road | Light viol. | TS reach % | Avg. ep. length | Episodes |",
          "|---:|---|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        p = pub.get((r["target_kmh"], r["traffic"], r["given"]), {})
        c = lambda k, nd=2: f"{_fmt(r[k], nd)} [{_fmt(p.get(k), nd)}]"
        md.append(f"| {r['target_kmh']} | {r['traffic']} | {r['given']} | {c('collision_rate')} | {c('off_road_rate')} | "
                  f"{c('traffic_light_violation_rate')} | {_fmt(r['target_speed_reach_pct'], 1)} [{_fmt(p.get('target_speed_reach_pct'), 1)}] | "
                  f"{_fmt(r['avg_episode_length'], 1)} | {r['episodes']} |")
    md += ["", "\"No\" rows: the unconditioned episodes of Tables 3/4 (the same rollouts for every target; only the reach test differs). "
           "\"Yes\": the target speed set on the ego (no waypoints). Reach: within 1 m/s of the target at some step before the episode ended."]
    (out / "table5_ood_target_speed.md").write_text("\n".join(md) + "\n")
    _write_json(out / "table5_ood_target_speed.json", {"ours": rows, "published": published.TABLE5, "setup": setups})
    log(f"wrote {out}/table5_ood_target_speed.md")
    update_eval_md(out)


def environment():
    return {"python": platform.python_version(), "machine": platform.machine(), "cpus": os.cpu_count(),
            "date": time.strftime("%Y-%m-%d %H:%M:%S")}


EVAL_MD = ONNX / "EVAL.md"


def update_eval_md(out: Path, md_path: Path = EVAL_MD):
    """Copies every <out>/<name>.md table into EVAL.md between the markers
    `<!-- table:<name>:begin -->` and `<!-- table:<name>:end -->` (only when
    `out` is the committed onnx/eval folder)."""
    if not md_path.exists() or Path(out).resolve() != DEFAULT_OUT.resolve():
        return
    text = md_path.read_text()
    for f in sorted(Path(out).glob("table*.md")):
        b, e = f"<!-- table:{f.stem}:begin -->", f"<!-- table:{f.stem}:end -->"
        if b in text and e in text:
            i, j = text.index(b) + len(b), text.index(e)
            text = text[:i] + "\n" + f.read_text().rstrip() + "\n" + text[j:]
    md_path.write_text(text)
