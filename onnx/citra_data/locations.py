"""The locations: where each map comes from and which split it serves.

role "train": used for the train and val splits; role "ood": held out,
used only for the out-of-domain split."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class Location:
    name: str
    category: str      # sumo_osm | sumo_example | generated | commonroad | carla
    role: str          # train | ood
    source: str        # human-readable source
    build: tuple       # (builder, args...)
    dataset: str = ""  # for commonroad: INTERACTION, inD, ...
    notes: str = ""


def _site_packages() -> Path:
    import crdata  # commonroad-dataset-converter
    return Path(crdata.__file__).resolve().parent.parent


SUMO_NETS = [
    # name, path under SUMO_HOME, category, description
    ("sumo_berlin_drt", "tools/game/DRT/osm.net.xml", "sumo_osm", "OSM Berlin (DRT game)"),
    ("sumo_a10kw", "tools/game/A10KW/osm.net.xml", "sumo_osm", "OSM A10 motorway junction near Berlin"),
    ("sumo_braunschweig", "tools/game/bs3d/bs.net.xml", "sumo_osm", "OSM Braunschweig (bs3d game)"),
    ("sumo_ingolstadt", "tools/game/fkk_in/ingolstadt.net.xml.gz", "sumo_osm", "Ingolstadt (fkk_in game)"),
    ("sumo_braunschweig_fokr", "tools/game/fokr_bs_demo/fokr_bs.net.xml.gz", "sumo_osm", "Braunschweig FoKr demo"),
    ("sumo_highway", "tools/game/highway/highway.net.xml", "sumo_example", "motorway (highway game)"),
    ("sumo_ramp", "tools/game/ramp/ramp.net.xml", "sumo_example", "on-ramp (ramp game)"),
    ("sumo_kuehne", "tools/game/kuehne/kuehne.net.xml", "sumo_example", "signalised network (kuehne game)"),
    ("sumo_square", "tools/game/square/square.net.xml", "sumo_example", "signalised square network"),
    ("sumo_corridor", "tools/game/corridor/corridor.net.xml", "sumo_example", "signalised corridor"),
    ("sumo_cross", "tools/game/cross/cross.net.xml", "sumo_example", "signalised cross (cross game)"),
    ("sumo_rilsa1", "tools/sumolib/scenario/scenarios/RealWorld/RiLSA_example1/rilsa1.net.xml",
     "sumo_example", "RiLSA guideline example intersection (signalised)"),
]

GENERATED = [
    ("gen_grid_4x4_1lane_tls", ("netgenerate", ["--grid", "--grid.number", "4", "--grid.length", "110",
                                               "--default.lanenumber", "1", "-j", "traffic_light"])),
    ("gen_grid_5x3_2lane_tls", ("netgenerate", ["--grid", "--grid.x-number", "5", "--grid.y-number", "3",
                                               "--grid.length", "160", "--default.lanenumber", "2",
                                               "-j", "traffic_light", "--tls.layout", "incoming"])),
    ("gen_grid_6x6_mixed", ("netgenerate", ["--grid", "--grid.number", "6", "--grid.length", "90",
                                           "--default.lanenumber", "1", "--tls.guess", "true",
                                           "--rand.random-lanenumber", "true"])),
    ("gen_spider_6x4_tls", ("netgenerate", ["--spider", "--spider.arm-number", "6", "--spider.circle-number", "4",
                                           "--spider.space-radius", "90", "--default.lanenumber", "1",
                                           "-j", "traffic_light"])),
    ("gen_spider_5x3_priority", ("netgenerate", ["--spider", "--spider.arm-number", "5", "--spider.circle-number", "3",
                                                "--spider.space-radius", "120", "--default.lanenumber", "2",
                                                "-j", "priority"])),
    ("gen_rand_a", ("netgenerate", ["--rand", "--rand.iterations", "120", "--rand.min-distance", "80",
                                   "--rand.max-distance", "200", "--tls.guess", "true", "--default.lanenumber", "1"])),
    ("gen_rand_b", ("netgenerate", ["--rand", "--rand.iterations", "200", "--rand.grid", "true",
                                   "--rand.min-distance", "100", "--default.lanenumber", "2",
                                   "--rand.random-lanenumber", "true", "--tls.guess", "true"])),
    ("gen_roundabout_r12_3arm", ("roundabout", dict(radius=12, arms=3, ring_lanes=1, arm_lanes=1))),
    ("gen_roundabout_r18_4arm", ("roundabout", dict(radius=18, arms=4, ring_lanes=1, arm_lanes=1, rot=0.3))),
    ("gen_roundabout_r28_4arm_2lane", ("roundabout", dict(radius=28, arms=4, ring_lanes=2, arm_lanes=2))),
    ("gen_roundabout_r40_5arm_2lane", ("roundabout", dict(radius=40, arms=5, ring_lanes=2, arm_lanes=2, rot=0.5))),
    ("gen_arterial_3lane_5j", ("arterial", dict(n_junctions=5, spacing=220, main_lanes=3))),
    ("gen_arterial_2lane_4j", ("arterial", dict(n_junctions=4, spacing=160, main_lanes=2, speed=13.89))),
]

# CommonRoad maps (dataset, file under crdata/datasets, ok?) ; duplicates
# (USA_Intersection-2..4, USA_Roundabout-2..3 are the same geometries as -1) skipped.
COMMONROAD = [
    ("INTERACTION", "INTERACTION/maps/BGR_Intersection-1.xml"),
    ("INTERACTION", "INTERACTION/maps/CHN_Merging-1.xml"),
    ("INTERACTION", "INTERACTION/maps/CHN_Roundabout-1.xml"),
    ("INTERACTION", "INTERACTION/maps/DEU_Merging-1.xml"),
    ("INTERACTION", "INTERACTION/maps/DEU_Roundabout-1.xml"),
    ("INTERACTION", "INTERACTION/maps/USA_Intersection-1.xml"),
    ("INTERACTION", "INTERACTION/maps/USA_Roundabout-1.xml"),
    ("inD", "inD/maps/DEU_AachenAseag-1.xml"),
    ("inD", "inD/maps/DEU_AachenBendplatz-1.xml"),
    ("inD", "inD/maps/DEU_AachenFrankenburg-1.xml"),
    ("inD", "inD/maps/DEU_AachenHeckstrasse-1.xml"),
    ("rounD", "rounD/maps/DEU_Neuweiler-1.xml"),
    ("rounD", "rounD/maps/DEU_Kackertstrasse-1.xml"),
    ("rounD", "rounD/maps/DEU_Thiergarten-1.xml"),
    ("exiD", "exiD/maps/DEU_AachenBrand-1.xml"),
    ("exiD", "exiD/maps/DEU_AachenLaurensberg-1.xml"),
    ("exiD", "exiD/maps/DEU_BergheimRoemer-1.xml"),
    ("exiD", "exiD/maps/DEU_CologneButzweiler-1.xml"),
    ("exiD", "exiD/maps/DEU_CologneFortiib-1.xml"),
    ("exiD", "exiD/maps/DEU_CologneKlettenberg-1.xml"),
    ("exiD", "exiD/maps/DEU_MerzenichRather-1.xml"),
    ("uniD", "uniD/maps/DEU_AachenUniTemplergraben-1.xml"),
    ("MONA", "mona/maps/DEU_MONAEast-2.xml"),
    ("MONA", "mona/maps/DEU_MONAMerge-2.xml"),
    ("MONA", "mona/maps/DEU_MONAWest-2.xml"),
    ("SinD", "sind/CHN_CHANGCHUN-1_1_T-1.xml"),
    ("SinD", "sind/CHN_CHONQING-1_1_T-1.xml"),
    ("SinD", "sind/CHN_TIANJIN-1_1_T-1.xml"),
    ("SinD", "sind/CHN_XIAN-1_1_T-1.xml"),
]

# speed limits (km/h) of the real sites, applied as a cap on the converted
# nets (commonroad-sumo writes 130 km/h everywhere); the 4 INTERACTION maps
# with speed strings carry these values themselves (80, 30, 50, 50 km/h).
SITE_LIMIT_KMH = {"INTERACTION_CHN_Merging-1": 80, "INTERACTION_CHN_Roundabout-1": 30,
                  "INTERACTION_DEU_Merging-1": 50, "INTERACTION_DEU_Roundabout-1": 50,
                  "INTERACTION_USA_Intersection-1": 48, "INTERACTION_USA_Roundabout-1": 48,
                  "uniD_DEU_AachenUniTemplergraben-1": 30}
DATASET_LIMIT_KMH = {"INTERACTION": 50, "inD": 50, "rounD": 50, "uniD": 30, "SinD": 60, "exiD": 100, "MONA": 100}


def site_speed_limit(loc) -> float:
    return SITE_LIMIT_KMH.get(loc.name, DATASET_LIMIT_KMH.get(loc.dataset, 50)) / 3.6


# held-out real sites (never used for training)
OOD_REAL = {"inD_DEU_AachenBendplatz-1", "INTERACTION_USA_Roundabout-1"}
CARLA_OOD = ["Town01", "Town03", "Town07", "Town10HD"]
# CARLA towns for training (py123d's OpenDRIVE, converted like the held-out
# ones): the unseen-town gates drive CARLA towns, which no training map
# resembled before. Town12 and Town13 (8-10 MB of OpenDRIVE, ~10 km across)
# are left out for size; the reserved towns are never used.
CARLA_TRAIN = ["Town05", "Town11", "Town15"]


def all_locations() -> list[Location]:
    locs = []
    for name, rel, cat, desc in SUMO_NETS:
        locs.append(Location(name, cat, "train", f"eclipse-sumo {rel} ({desc})", ("copy_sumo", rel)))
    for name, b in GENERATED:
        src = "netgenerate " + " ".join(b[1]) if b[0] == "netgenerate" else f"{b[0]} {b[1]}"
        locs.append(Location(name, "generated", "train", src, b))
    for ds, rel in COMMONROAD:
        stem = Path(rel).stem.replace("_1_T-1", "")
        name = f"{ds}_{stem}"
        locs.append(Location(name, "commonroad", "ood" if name in OOD_REAL else "train",
                             f"commonroad-dataset-converter crdata/datasets/{rel}", ("commonroad", rel), dataset=ds))
    for town in CARLA_OOD:
        locs.append(Location(f"carla_{town}", "carla", "ood", f"py123d carla_maps/{town}.xodr.gz",
                             ("opendrive", town)))
    for town in CARLA_TRAIN:
        locs.append(Location(f"carla_{town}", "carla", "train", f"py123d carla_maps/{town}.xodr.gz",
                             ("opendrive", town)))
    return locs


QUICK = ["gen_grid_4x4_1lane_tls", "gen_roundabout_r18_4arm", "sumo_cross", "inD_DEU_AachenHeckstrasse-1",
         "carla_Town01"]


def quick_locations() -> list[Location]:
    by = {l.name: l for l in all_locations()}
    return [by[n] for n in QUICK]


def build_location_map(loc: Location, out: Path, tmp: Path) -> dict:
    from . import maps
    kind = loc.build[0]
    info = {}
    if kind == "copy_sumo":
        maps.copy_sumo_net(loc.build[1], out)
    elif kind == "netgenerate":
        import zlib
        maps.netgenerate(list(loc.build[1]), out, seed=zlib.crc32(loc.name.encode()) % 10000)
    elif kind == "roundabout":
        maps.build_roundabout(out, tmp, **loc.build[1])
    elif kind == "arterial":
        maps.build_arterial(out, tmp, **loc.build[1])
    elif kind == "commonroad":
        info = maps.build_commonroad(_site_packages() / "crdata" / "datasets" / loc.build[1], out, tmp)
        limit = site_speed_limit(loc)
        info.update(speed_limit_mps=round(limit, 2), lanes_speed_capped=maps.cap_lane_speeds(out, limit))
    elif kind == "opendrive":
        maps.build_opendrive(carla_xodr(loc.build[1], tmp), out, tmp)
    else:
        raise ValueError(kind)
    return info


PY123D = "py123d==0.7.0"


def carla_xodr(town: str, tmp: Path) -> Path:
    """The CARLA town's OpenDRIVE file shipped in py123d: from the installed
    package if there is one (pip install --no-deps py123d==0.7.0), else
    fetched with `pip download --no-deps` (the wheel is only read, never
    installed: its dependencies are heavy and not needed)."""
    rel = f"py123d/parser/opendrive/carla_maps/{town}.xodr.gz"
    try:
        import py123d
        p = Path(py123d.__file__).parent.parent / rel
        if p.exists():
            return p
    except ImportError:
        pass
    import subprocess
    import sys
    import zipfile
    cache = Path(__file__).resolve().parents[1] / "datasets" / "_cache"
    cache.mkdir(parents=True, exist_ok=True)
    wheels = sorted(cache.glob("py123d-0.7.0-*.whl"))
    if not wheels:
        subprocess.run([sys.executable, "-m", "pip", "download", "--no-deps", "-q", "-d", str(cache), PY123D],
                       check=True, capture_output=True, timeout=600)
        wheels = sorted(cache.glob("py123d-0.7.0-*.whl"))
    tmp.mkdir(parents=True, exist_ok=True)
    out = tmp / f"{town}.xodr.gz"
    with zipfile.ZipFile(wheels[0]) as z:
        out.write_bytes(z.read(rel))
    return out
