#!/usr/bin/env bash
# Generates the small co-simulation scenario of `make test-sumo` into DIR:
# a 3 x 3 grid of traffic-light junctions (120 m blocks, two lanes each way,
# 80 m dead-end arms at the fringe) and 60 passenger trips from fringe to
# fringe over 90 s, routed and validated. Fixed seeds: the files are the
# same on every run with the same SUMO (1.28.0, from build/pyenv).
#   usage: make_grid.sh PYTHON DIR
set -euo pipefail
py="$1"
out="$2"
sp="$("$py" -c 'import sumo, os; print(os.path.dirname(sumo.__file__))')"
export SUMO_HOME="$sp"
export PROJ_DATA="$sp/data/proj"
mkdir -p "$out"
"$sp/bin/netgenerate" --grid --grid.number 3 --grid.length 120 --grid.attach-length 80 \
  --default.lanenumber 2 --default-junction-type traffic_light --no-turnarounds true \
  --default.speed 13.89 --seed 1 -o "$out/grid.net.xml" > "$out/netgenerate.log" 2>&1
"$py" "$sp/tools/randomTrips.py" -n "$out/grid.net.xml" -r "$out/grid.rou.xml" -o "$out/grid.trips.xml" \
  --seed 7 --begin 0 --end 90 --period 1.5 --fringe-factor 100 --min-distance 250 --validate \
  --trip-attributes 'departLane="best" departSpeed="max"' > "$out/randomTrips.log" 2>&1
echo "scenario: $out/grid.net.xml ($(grep -c '<tlLogic' "$out/grid.net.xml") traffic lights)," \
  "$out/grid.rou.xml ($(grep -c '<vehicle ' "$out/grid.rou.xml") vehicles)"
