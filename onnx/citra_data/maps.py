"""Building the SUMO networks of all locations (copied, generated,
converted from CommonRoad or from OpenDRIVE) and reading their lights."""
from __future__ import annotations

import gzip
import math
import re
import shutil
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from .conventions import light_id


def sumo_home() -> Path:
    import sumo  # eclipse-sumo wheel
    return Path(sumo.SUMO_HOME)


def sumo_bin(name: str) -> str:
    p = sumo_home() / "bin" / name
    return str(p) if p.exists() else name


def _run(cmd, cwd=None, timeout=600):
    r = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout)
    if r.returncode != 0:
        raise RuntimeError(f"{cmd[0]} failed ({r.returncode}): {r.stderr[-2000:]}")
    return r


# ------------------------------------------------------------------ lights

def light_table(net_path):
    """Lights of a net: one per controlled link, sorted by (tlLogicId, linkIndex).
    Returns (ids [L] str, pos [L,3] float32 stop-line x, y, heading, tl_of_light list, link_index list)."""
    lanes = {}
    links = {}
    for ev, el in ET.iterparse(str(net_path), events=("end",)):
        if el.tag == "lane":
            lanes[el.get("id")] = el.get("shape")
        elif el.tag == "connection" and el.get("tl") is not None and el.get("linkIndex") is not None:
            key = (el.get("tl"), int(el.get("linkIndex")))
            if key not in links:
                links[key] = f"{el.get('from')}_{el.get('fromLane')}"
        if el.tag in ("edge", "junction", "connection"):
            el.clear()
    keys = sorted(links)
    ids = np.array([light_id(t, i) for t, i in keys], dtype=str) if keys else np.zeros(0, dtype="<U1")
    pos = np.zeros((len(keys), 3), dtype=np.float32)
    for n, k in enumerate(keys):
        shp = lanes.get(links[k])
        if not shp:
            continue
        pts = np.array([[float(v) for v in p.split(",")[:2]] for p in shp.split()])
        if len(pts) >= 2:
            d = pts[-1] - pts[-2]
            pos[n] = (pts[-1, 0], pts[-1, 1], math.atan2(d[1], d[0]))
        else:
            pos[n, :2] = pts[-1]
    return ids, pos, [k[0] for k in keys], [k[1] for k in keys]


def net_stats(net_path) -> dict:
    """Lane length (km) open to passenger cars, counts of edges/junctions/TLs."""
    km = 0.0
    n_edges = n_tl = n_junc = 0
    for ev, el in ET.iterparse(str(net_path), events=("end",)):
        if el.tag == "edge" and el.get("function") != "internal":
            n_edges += 1
            for ln in el.findall("lane"):
                allow, disallow = ln.get("allow"), ln.get("disallow")
                ok = (allow is None or "passenger" in allow.split()) and \
                     (disallow is None or "passenger" not in disallow.split())
                if allow == "all":
                    ok = True
                if ok:
                    km += float(ln.get("length", 0)) / 1000.0
            el.clear()
        elif el.tag == "tlLogic":
            n_tl += 1
        elif el.tag == "junction" and el.get("type") != "internal":
            n_junc += 1
    return {"lane_km": round(km, 3), "edges": n_edges, "junctions": n_junc, "tl_logics": n_tl}


# ------------------------------------------------------------------ builders

def copy_sumo_net(rel_path: str, out: Path) -> None:
    src = sumo_home() / rel_path
    if str(src).endswith(".gz"):
        with gzip.open(src, "rb") as f, open(out, "wb") as g:
            shutil.copyfileobj(f, g)
    else:
        shutil.copyfile(src, out)


def netgenerate(args: list[str], out: Path, seed: int) -> None:
    _run([sumo_bin("netgenerate"), *args, "--seed", str(seed), "--no-turnarounds", "true",
          "--offset.disable-normalization", "true", "-o", str(out)])


def _write_plain(tmp: Path, nodes, edges, roundabout=None):
    with open(tmp / "n.nod.xml", "w") as f:
        f.write("<nodes>\n")
        for nid, x, y, typ in nodes:
            f.write(f'  <node id="{nid}" x="{x:.2f}" y="{y:.2f}" type="{typ}"/>\n')
        f.write("</nodes>\n")
    with open(tmp / "e.edg.xml", "w") as f:
        f.write("<edges>\n")
        for eid, a, b, lanes, speed, shape, prio in edges:
            sh = f' shape="{shape}"' if shape else ""
            f.write(f'  <edge id="{eid}" from="{a}" to="{b}" numLanes="{lanes}" speed="{speed:.2f}" priority="{prio}"{sh}/>\n')
        if roundabout:
            f.write(f'  <roundabout nodes="{" ".join(roundabout[0])}" edges="{" ".join(roundabout[1])}"/>\n')
        f.write("</edges>\n")


def _netconvert_plain(tmp: Path, out: Path, extra=()):
    _run([sumo_bin("netconvert"), "-n", str(tmp / "n.nod.xml"), "-e", str(tmp / "e.edg.xml"),
          "--no-turnarounds", "true", "--offset.disable-normalization", "true",
          "--junctions.corner-detail", "5", *extra, "-o", str(out)])


def build_roundabout(out: Path, tmp: Path, radius: float, arms: int, ring_lanes: int, arm_lanes: int,
                     arm_len: float = 150.0, rot: float = 0.0) -> None:
    """A roundabout (counter-clockwise, right-hand traffic) with `arms` arms."""
    tmp.mkdir(parents=True, exist_ok=True)
    nodes, edges = [], []
    ring_ids = []
    angs = [rot + 2 * math.pi * k / arms for k in range(arms)]
    for k, a in enumerate(angs):
        nodes.append((f"r{k}", radius * math.cos(a), radius * math.sin(a), "priority"))
        nodes.append((f"o{k}", (radius + arm_len) * math.cos(a), (radius + arm_len) * math.sin(a), "priority"))
        ring_ids.append(f"r{k}")
    ring_edges = []
    for k in range(arms):
        a0, a1 = angs[k], angs[(k + 1) % arms] + (2 * math.pi if k == arms - 1 else 0)
        pts = [(radius * math.cos(a0 + (a1 - a0) * s / 8), radius * math.sin(a0 + (a1 - a0) * s / 8)) for s in range(9)]
        shape = " ".join(f"{x:.2f},{y:.2f}" for x, y in pts)
        eid = f"ring{k}"
        ring_edges.append(eid)
        edges.append((eid, f"r{k}", f"r{(k + 1) % arms}", ring_lanes, 8.33, shape, 3))
        edges.append((f"in{k}", f"o{k}", f"r{k}", arm_lanes, 13.89, None, 1))
        edges.append((f"out{k}", f"r{k}", f"o{k}", arm_lanes, 13.89, None, 1))
    _write_plain(tmp, nodes, edges, (ring_ids, ring_edges))
    _netconvert_plain(tmp, out)


def build_arterial(out: Path, tmp: Path, n_junctions: int, spacing: float, main_lanes: int,
                   side_lanes: int = 1, side_len: float = 150.0, speed: float = 16.67) -> None:
    """A straight multi-lane arterial with signalised side streets."""
    tmp.mkdir(parents=True, exist_ok=True)
    nodes = [("w", 0.0, 0.0, "priority"), ("e", (n_junctions + 1) * spacing, 0.0, "priority")]
    edges = []
    chain = ["w"]
    for k in range(n_junctions):
        x = (k + 1) * spacing
        nodes += [(f"j{k}", x, 0.0, "traffic_light"), (f"n{k}", x, side_len, "priority"),
                  (f"s{k}", x, -side_len, "priority")]
        chain.append(f"j{k}")
        for s in ("n", "s"):
            edges.append((f"{s}{k}in", f"{s}{k}", f"j{k}", side_lanes, 11.11, None, 1))
            edges.append((f"{s}{k}out", f"j{k}", f"{s}{k}", side_lanes, 11.11, None, 1))
    chain.append("e")
    for a, b in zip(chain[:-1], chain[1:]):
        edges.append((f"{a}_{b}", a, b, main_lanes, speed, None, 3))
        edges.append((f"{b}_{a}", b, a, main_lanes, speed, None, 3))
    _write_plain(tmp, nodes, edges)
    _netconvert_plain(tmp, out, ["--tls.default-type", "static", "--tls.left-green.time", "6"])


_KMH = re.compile(r">\s*([0-9]+(?:\.[0-9]+)?)\s*kmh\s*<")


def patch_commonroad_xml(text: str) -> tuple[str, int]:
    """Replace speed strings like '50kmh' (4 INTERACTION maps) by m/s values."""
    n = len(_KMH.findall(text))
    return _KMH.sub(lambda m: f">{float(m.group(1)) / 3.6:.4f}<", text), n


def build_commonroad(src: Path, out: Path, tmp: Path) -> dict:
    """CommonRoad lanelet map -> SUMO net (same frame) via commonroad-sumo."""
    import logging
    import warnings
    logging.getLogger("commonroad_sumo").setLevel(logging.CRITICAL)
    logging.getLogger().setLevel(logging.ERROR)
    from commonroad.common.file_reader import CommonRoadFileReader
    from commonroad_sumo.cr2sumo.map_converter.map_converter import CR2SumoMapConverter
    tmp.mkdir(parents=True, exist_ok=True)
    text, npatched = patch_commonroad_xml(Path(src).read_text())
    patched = tmp / Path(src).name
    patched.write_text(text)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scenario, _ = CommonRoadFileReader(str(patched)).open()
        (tmp / "sumo").mkdir(parents=True, exist_ok=True)
        proj = CR2SumoMapConverter(scenario).create_sumo_files(tmp / "sumo")
    nets = sorted((tmp / "sumo").glob("*.net.xml"))
    if proj is None or not nets:
        raise RuntimeError("commonroad-sumo: netconvert failed")
    shutil.copyfile(nets[0], out)
    return {"patched_speed_strings": npatched}


_LANE_SPEED = re.compile(r'(<lane [^>]*?speed=")([0-9.]+)(")')


def cap_lane_speeds(net: Path, vmax: float) -> int:
    """Cap every lane's speed at vmax (m/s). commonroad-sumo writes 130 km/h
    on every edge (its overwrite_speed_limit default); curvature-limited
    junction lanes that are already slower are kept. Returns lanes changed."""
    text = Path(net).read_text()
    n = 0

    def sub(m):
        nonlocal n
        v = float(m.group(2))
        if v > vmax + 1e-6:
            n += 1
            return f"{m.group(1)}{vmax:.2f}{m.group(3)}"
        return m.group(0)
    Path(net).write_text(_LANE_SPEED.sub(sub, text))
    return n


# OpenDRIVE lane types left out of the converted nets, so that a CARLA town
# converted here looks like CARLA's own Lanelet2 export of it (torchdrivesim's
# files): those hold driving lanes only. netconvert's default type map keeps
# "parking" (a 2.5-3.5 m strip along the kerb) and "bidirectional" (a shared
# turn lane in the median) as car lanes: the birdview's road came out 35%
# wider than the Lanelet2 town's (drivable-area IoU 0.76 on Town03) and SUMO's
# cars drove in the parking strips. Measured by
# onnx/tests/test_raster_consistency.py.
OPENDRIVE_DISCARD = ("parking", "bidirectional")


def opendrive_typemap(tmp: Path) -> Path:
    """SUMO's own OpenDRIVE type map with OPENDRIVE_DISCARD discarded."""
    src = (sumo_home() / "data" / "typemap" / "opendriveNetconvert.typ.xml").read_text()
    for t in OPENDRIVE_DISCARD:
        src, n = re.subn(rf'<type id="{t}"[^>]*/>', f'<type id="{t}" discard="true"/>', src)
        if n != 1:
            raise RuntimeError(f"SUMO's OpenDRIVE type map has no single type {t!r}")
    out = tmp / "opendrive.typ.xml"
    out.write_text(src)
    return out


def build_opendrive(src_gz: Path, out: Path, tmp: Path) -> None:
    """CARLA OpenDRIVE (.xodr.gz from py123d) -> SUMO net. The OpenDRIVE frame
    is kept (no offset normalisation); CARLA's own (left-handed) frame is
    y-mirrored. Lane types in OPENDRIVE_DISCARD are left out."""
    tmp.mkdir(parents=True, exist_ok=True)
    x = tmp / Path(src_gz).name.replace(".gz", "")
    with gzip.open(src_gz, "rb") as f, open(x, "wb") as g:
        shutil.copyfileobj(f, g)
    _run([sumo_bin("netconvert"), "--opendrive-files", str(x), "--offset.disable-normalization", "true",
          "--type-files", str(opendrive_typemap(tmp)),
          "--tls.guess-signals", "true", "--junctions.corner-detail", "5", "-o", str(out)])
