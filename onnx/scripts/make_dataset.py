#!/usr/bin/env python3
"""Regenerate the simulated control-itra dataset deterministically.

    python onnx/scripts/make_dataset.py            # full (~50k+ train segments)
    python onnx/scripts/make_dataset.py --quick    # ~1 minute, a few locations
    python onnx/scripts/make_dataset.py --stops 0.1 --maps-from onnx/datasets/v1-8s --out onnx/datasets/stops-v1   # supplement
    python onnx/scripts/make_dataset.py --only carla_Town05 carla_Town11 carla_Town15 --train-frames 80 --out onnx/datasets/carla-8s
    python onnx/scripts/combine_datasets.py onnx/datasets/v1-8s onnx/datasets/carla-8s --out onnx/datasets/v1-8s-carla
    python onnx/scripts/make_dataset.py --more-runs 6 --train-frames 80 --maps-from onnx/datasets/v1-8s --out onnx/datasets/more-v1
    python onnx/scripts/combine_datasets.py onnx/datasets/v1-8s onnx/datasets/more-v1 --out onnx/datasets/v1-8s-x3
    python onnx/scripts/make_dataset.py --plots-only    # data-card plots of onnx/datasets/v2
    python onnx/scripts/make_dataset.py --real interaction --input INTERACTION/recorded_trackfiles/DR_USA_Roundabout_FT \
        --map INTERACTION/maps/DR_USA_Roundabout_FT.osm --location DR_USA_Roundabout_FT
    python onnx/scripts/make_dataset.py --real levelx --input inD/data --map inD/maps/lanelets/01_bendplatz/location1.osm \
        --location inD_bendplatz

Output: onnx/datasets/v2/{train,val,ood}/<location>/runNN.npz, maps/, manifest.json
"""
import argparse
import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=HERE.parent / "datasets" / "v2")
    ap.add_argument("--quick", action="store_true", help="a few locations, short runs (tests)")
    ap.add_argument("--procs", type=int, default=2)
    ap.add_argument("--only", nargs="*", help="restrict to these location names")
    ap.add_argument("--keep-work", action="store_true", help="keep SUMO work files (debugging)")
    ap.add_argument("--stops", type=float, default=0.0, metavar="SHARE",
                    help="build a supplement: this share of trips halts once in a lane (cars queue or pass); "
                         "one 360 s train run and one val run per location, on the maps of --maps-from")
    ap.add_argument("--maps-from", type=Path, help="the build whose maps (and training locations) a supplement uses")
    ap.add_argument("--more-runs", type=int, default=0, metavar="N",
                    help="build a supplement: N more training runs per location of --maps-from (new seeds, "
                         "its maps, train split only; combine_datasets.py joins it to the build)")
    ap.add_argument("--train-frames", type=int, help="frames per training segment (default 40; v1-8s and carla-8s: 80)")
    ap.add_argument("--plots", type=Path, nargs="?", const=HERE.parent / "data_plots",
                    help="after generating, write the data-card plots (default onnx/data_plots)")
    ap.add_argument("--plots-only", action="store_true", help="only (re)make the plots of an existing dataset")
    real = ap.add_argument_group("real data (instead of simulation)")
    real.add_argument("--real", choices=["interaction", "levelx"],
                      help="convert recordings: INTERACTION (vehicle_tracks_*.csv) or levelX (highD/inD/rounD/exiD/uniD)")
    real.add_argument("--input", type=Path, help="directory searched recursively for recordings")
    real.add_argument("--map", type=Path, help="map file of the location (Lanelet2 .osm or SUMO .net.xml)")
    real.add_argument("--location", help="location name for the shards")
    real.add_argument("--val-every", type=int, default=5, help="every N-th recording goes to val (0: none)")
    a = ap.parse_args()
    a.out = a.out.resolve()     # the SUMO runs work in other directories: a relative path would not reach the maps
    if os.environ.get("VIRTUAL_ENV") is None:
        venv = HERE.parent / ".venv" / "bin"
        if venv.exists():
            os.environ["PATH"] = f"{venv}{os.pathsep}{os.environ['PATH']}"
    if a.real:
        from citra_data.real import make_real_dataset
        out = a.out if a.out != HERE.parent / "datasets" / "v2" else HERE.parent / "datasets" / f"real_{a.real}"
        s = make_real_dataset(a.real, a.input, out, a.location or a.input.name, map_file=a.map, val_every=a.val_every)
        print(f"{s['segments']} segments, drops {s['drops']}; manifest: {out / 'manifest.json'}")
        return
    if a.plots_only:
        from citra_data.plots import make_all
        print(make_all(a.out, a.plots or HERE.parent / "data_plots"))
        return
    from citra_data.pipeline import generate
    if (a.stops > 0 or a.more_runs > 0) != (a.maps_from is not None):
        ap.error("--maps-from goes with --stops or --more-runs")
    m = generate(a.out, quick=a.quick, procs=a.procs, only=a.only, keep_work=a.keep_work,
                 log=lambda s: print(s, flush=True), stops=a.stops,
                 maps_from=a.maps_from.resolve() if a.maps_from else None, train_frames=a.train_frames,
                 more_runs=a.more_runs)
    print(f"done in {m['generation_seconds']} s: {m['totals']} segments; drops {m['drops']}")
    print(f"manifest: {a.out / 'manifest.json'}")
    failed = [r for r in m["runs"] if not r["ok"]]
    if failed or not m["totals"]:
        # a data set with missing runs is not the one the manifest's plans describe
        sys.exit(f"{len(failed)} of {len(m['runs'])} SUMO runs failed (first: {failed[0]['error'] if failed else 'no segments'})")
    if a.plots:
        from citra_data.plots import make_all
        make_all(a.out, a.plots)
        print(f"plots: {a.plots}")


if __name__ == "__main__":
    main()
