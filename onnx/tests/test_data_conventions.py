import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from citra_data.conventions import (LIGHT_GREEN, LIGHT_OFF, LIGHT_RED, LIGHT_YELLOW, centre_to_fcd,
                                    default_lr, fcd_to_centre, light_id, sumo_tl_char, sumo_tl_states,
                                    wrap_angle)


@pytest.mark.parametrize("angle,heading,dx,dy", [
    (0.0, math.pi / 2, 0.0, -1.0),     # SUMO north -> heading +pi/2, centre south of front
    (90.0, 0.0, -1.0, 0.0),            # east
    (180.0, -math.pi / 2, 0.0, 1.0),   # south (wrapped to -pi/2)
    (270.0, math.pi, 1.0, 0.0),        # west
    (45.0, math.pi / 4, -math.sqrt(0.5), -math.sqrt(0.5)),
])
def test_fcd_to_centre_cardinal(angle, heading, dx, dy):
    L = 4.0
    cx, cy, h = fcd_to_centre(100.0, 200.0, angle, L)
    assert cx == pytest.approx(100.0 + dx * L / 2, abs=1e-9)
    assert cy == pytest.approx(200.0 + dy * L / 2, abs=1e-9)
    assert float(wrap_angle(h - heading)) == pytest.approx(0.0, abs=1e-9)


def test_fcd_roundtrip_vectorised():
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-1e4, 1e4, 100), rng.uniform(-1e4, 1e4, 100)
    a, L = rng.uniform(0, 360, 100), rng.uniform(2, 18, 100)
    cx, cy, h = fcd_to_centre(x, y, a, L)
    assert np.all((h > -math.pi) & (h <= math.pi))
    x2, y2, a2 = centre_to_fcd(cx, cy, h, L)
    np.testing.assert_allclose(x2, x, atol=1e-8)
    np.testing.assert_allclose(y2, y, atol=1e-8)
    np.testing.assert_allclose(np.cos(np.radians(a2 - a)), 1.0, atol=1e-12)


def test_wrap_angle():
    np.testing.assert_allclose(wrap_angle([3 * math.pi, -math.pi, 0.5, -7.0]),
                               [math.pi, math.pi, 0.5, -7.0 + 2 * math.pi])


def test_light_codes():
    assert [sumo_tl_char(c) for c in "rsyuGgoOx"] == [LIGHT_RED, LIGHT_RED, LIGHT_YELLOW, LIGHT_YELLOW,
                                                      LIGHT_GREEN, LIGHT_GREEN, LIGHT_OFF, LIGHT_OFF, LIGHT_OFF]
    s = sumo_tl_states("GgrysuoO")
    assert s.dtype == np.int8
    assert s.tolist() == [3, 3, 1, 2, 1, 2, 0, 0]
    assert light_id("J3", 7) == "J3:7"


def test_default_lr():
    assert float(default_lr(4.5, 0)) == pytest.approx(0.39 * 4.5, rel=1e-6)
    np.testing.assert_allclose(default_lr([4.0, 10.0], [0, 2]), [0.39 * 4.0, 0.30 * 10.0], rtol=1e-6)


NET = """<net version="1.20">
  <location netOffset="-100.00,-50.00" convBoundary="0,0,200,100" origBoundary="0,0,1,1" projParameter="!"/>
  <edge id="a" from="n1" to="n2">
    <lane id="a_0" index="0" speed="13.89" length="100.00" shape="0.00,0.00 100.00,0.00"/>
    <lane id="a_1" index="1" speed="13.89" length="100.00" shape="0.00,3.20 100.00,3.20"/>
  </edge>
  <edge id="b" from="n3" to="n2">
    <lane id="b_0" index="0" speed="13.89" length="50.00" shape="110.00,-50.00 110.00,-10.00"/>
  </edge>
  <tlLogic id="T" type="static" programID="0" offset="0">
    <phase duration="30" state="GGr"/>
  </tlLogic>
  <connection from="a" to="c" fromLane="0" toLane="0" tl="T" linkIndex="1" dir="s" state="o"/>
  <connection from="a" to="c" fromLane="1" toLane="1" tl="T" linkIndex="0" dir="s" state="o"/>
  <connection from="b" to="c" fromLane="0" toLane="0" tl="T" linkIndex="2" dir="r" state="o"/>
  <connection from="a" to="d" fromLane="0" toLane="0" dir="r" state="M"/>
</net>
"""


def test_light_table(tmp_path):
    from citra_data.maps import light_table
    p = tmp_path / "t.net.xml"
    p.write_text(NET)
    ids, pos, tl, li = light_table(p)
    assert ids.tolist() == ["T:0", "T:1", "T:2"]
    np.testing.assert_allclose(pos[0], [100.0, 3.2, 0.0], atol=1e-5)   # raw shape coords, no netOffset
    np.testing.assert_allclose(pos[1], [100.0, 0.0, 0.0], atol=1e-5)
    np.testing.assert_allclose(pos[2], [110.0, -10.0, math.pi / 2], atol=1e-5)


def test_commonroad_speed_patch():
    from citra_data.maps import patch_commonroad_xml
    txt, n = patch_commonroad_xml("<additionalValue>50kmh</additionalValue><v>36kmh</v><x>5</x>")
    assert n == 2
    assert "<additionalValue>13.8889</additionalValue>" in txt and "<v>10.0000</v>" in txt


def test_dataset_hash_is_its_content_not_its_timing(tmp_path):
    """The same data regenerated (other wall-clock seconds, other worker
    count, other key order) hashes the same; one segment more does not."""
    from citra_data.loader import manifest_content_hash
    run = {"location": "a", "seed": 7, "rows": 100, "segments": 3, "seconds": 1.5, "sim_seconds": 1.2}
    first = {"dataset": "d", "generation_seconds": 700.1, "processes": 2, "runs": [run], "totals": {"train": 3}}
    again = {"totals": {"train": 3}, "runs": [dict(run, seconds=9.0, sim_seconds=8.0)], "processes": 1,
             "generation_seconds": 12.0, "dataset": "d"}
    more = dict(first, totals={"train": 4})
    hashes = []
    for i, m in enumerate((first, again, more)):
        (tmp_path / str(i)).mkdir()
        (tmp_path / str(i) / "manifest.json").write_text(json.dumps(m))
        hashes.append(manifest_content_hash(tmp_path / str(i)))
    assert hashes[0] == hashes[1] != hashes[2]
    assert len(hashes[0]) == 16
