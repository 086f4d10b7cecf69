"""The ctypes binding renders through libcitra (skips without the library or a map)."""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from citra_data.loader import DEFAULT_ROOT  # noqa: E402
from citra_train import render as R  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
MAPS = sorted((DEFAULT_ROOT / "maps").glob("*.net.xml"))


@pytest.fixture(scope="module")
def citra():
    try:
        return R.Citra()
    except R.CitraError as e:
        pytest.skip(str(e))


def _map(citra):
    for p in MAPS:
        try:
            return citra.load_map(p)
        except R.CitraError:
            continue
    pytest.skip(f"no loadable map under {DEFAULT_ROOT / 'maps'}")


def test_missing_map_is_a_clear_error(citra):
    with pytest.raises(R.CitraError, match="No such file"):
        citra.load_map("/nonexistent/x.net.xml")
    with pytest.raises(R.CitraError, match="unknown map format"):
        citra.load_map(__file__)


def test_render_ego_and_waypoint(citra):
    m = _map(citra)
    sc = R.RenderScene(m)
    ids = sc.add_agents([4.5, 4.5], [1.9, 1.9], [1.75, 1.75], [[0, 0, 0.3, 5.0], [8.0, 0.0, 0.0, 5.0]])
    bv = sc.render(ids[:1])
    assert bv.shape == (1, 9, 64, 64) and bv.dtype == np.float32
    ego = bv[0, R.CHANNELS.index("ego")]
    assert 18 < ego.sum() < 32                    # 4.5 x 1.9 m at 0.6 m/px ~ 24 px
    rows, cols = np.nonzero(ego > 0.5)
    assert abs(rows.mean() - (R.EGO_ROW - 0.5)) < 1.5 and abs(cols.mean() - (R.EGO_COL - 0.5)) < 1.5
    assert bv[0, R.WAYPOINT_CH].sum() == 0
    sc.set_waypoint(ids[0], (0.0, 10.0))
    bv = sc.render(ids[:1])
    assert bv[0, R.WAYPOINT_CH].sum() > 20         # a 2 m disc ~ 35 px
    sc.set_waypoint(ids[0], None)
    assert sc.render(ids[:1])[0, R.WAYPOINT_CH].sum() == 0
    # the other agent is visible, and parking it far away removes it
    assert bv[0, R.CHANNELS.index("other_agents")].sum() > 10
    sc.set_states(ids, [[0, 0, 0.3, 5.0], [R.PARK_X, R.PARK_Y, 0, 0]])
    assert sc.render(ids[:1])[0, R.CHANNELS.index("other_agents")].sum() == 0
    # batch render = single renders
    both = sc.render(ids)
    assert np.array_equal(both[0], sc.render(ids[:1])[0])


def test_bad_arguments_raise(citra):
    m = _map(citra)
    sc = R.RenderScene(m)
    with pytest.raises(R.CitraError):
        sc.add_agent(-1.0, 1.9, 1.0, [0, 0, 0, 0])
    with pytest.raises(R.CitraError, match="not found|unknown|NOT_FOUND|no agent"):
        sc.render([12345])
    with pytest.raises(R.CitraError):
        sc.set_lights(np.zeros(len(m.light_ids) + 1))
