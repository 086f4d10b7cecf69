#!/usr/bin/env bash
# Generates the unsignalised scenario of `make test-sumo-component` into DIR:
# a netgenerate spider net (5 arms, 3 rings, 60 m apart, priority junctions,
# no traffic lights) and 40 validated passenger trips over 80 s; plus a copy
# of the grid as a gzipped net named by a .sumocfg alone (run make_grid.sh
# into DIR first). Fixed seeds: the same files on every run with SUMO 1.28.0.
#   usage: make_unsignalised.sh PYTHON DIR
set -euo pipefail
py="$1"
out="$2"
sp="$("$py" -c 'import sumo, os; print(os.path.dirname(sumo.__file__))')"
export SUMO_HOME="$sp"
export PROJ_DATA="$sp/data/proj"
mkdir -p "$out/gz"
"$sp/bin/netgenerate" --spider --spider.arm-number 5 --spider.circle-number 3 --spider.space-radius 60 \
  --spider.omit-center true --default-junction-type priority --default.lanenumber 1 --default.speed 13.89 \
  --no-turnarounds true --seed 1 -o "$out/spider.net.xml" > "$out/netgenerate-spider.log" 2>&1
"$py" "$sp/tools/randomTrips.py" -n "$out/spider.net.xml" -r "$out/spider.rou.xml" -o "$out/spider.trips.xml" \
  --seed 5 --begin 0 --end 80 --period 2 --fringe-factor 100 --min-distance 150 --validate \
  --trip-attributes 'departLane="best" departSpeed="max"' > "$out/randomTrips-spider.log" 2>&1
gzip -c "$out/grid.net.xml" > "$out/gz/grid.net.xml.gz"
cp "$out/grid.rou.xml" "$out/gz/grid.rou.xml"
cat > "$out/gz/grid.sumocfg" <<CFG
<configuration>
  <input><net-file value="grid.net.xml.gz"/><route-files value="grid.rou.xml"/></input>
  <time><step-length value="0.1"/></time>
</configuration>
CFG
echo "scenario: $out/spider.net.xml ($(grep -c '<junction .*type="priority"' "$out/spider.net.xml") priority junctions," \
  "$(grep -c '<tlLogic' "$out/spider.net.xml" || true) traffic lights), $(grep -c '<vehicle ' "$out/spider.rou.xml") vehicles"
