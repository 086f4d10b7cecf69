#!/usr/bin/env bash
# A sumo-gui picture of the co-simulation (docs/sumo.md): `make test-sumo`'s
# grid, half the cars driven by control-itra (magenta), the rest by SUMO
# (yellow), through libtraci and sumo-gui under Xvfb (apt-get install xvfb).
# Run `make sumo-component build/integ/sumo_cosim_traci test-sumo` first.
#   usage: scripts/sumo_gui_screenshot.sh OUT.png [STEP]
set -euo pipefail
out="$1"
step="${2:-350}"
cd "$(dirname "$0")/.."
sp="$(build/pyenv/bin/python -c 'import sumo, os; print(os.path.dirname(sumo.__file__))')"
export SUMO_HOME="$sp" PROJ_DATA="$sp/data/proj"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
# Around the middle junction (B1 at 200, 200), zoomed so cars show as cars.
cat > "$tmp/view.xml" <<XML
<viewsettings>
  <scheme name="real world"/>
  <viewport zoom="170" x="200" y="200"/>
</viewsettings>
XML
xvfb-run -a -s "-screen 0 1280x1024x24" build/integ/sumo_cosim_traci --net build/sumo/grid.net.xml \
  --routes build/sumo/grid.rou.xml --gui --share 0.5 --seed 1 --steps $((step + 20)) \
  --screenshot "$step:$(realpath -m "$out")" --sumo-arg --window-size --sumo-arg 1000,800 \
  --sumo-arg --gui-settings-file --sumo-arg "$tmp/view.xml" > "$tmp/report.txt" 2>&1 \
  || { cat "$tmp/report.txt"; exit 1; }
grep -E 'backend|vehicles  ' "$tmp/report.txt"
echo "wrote $out (step $step)"
