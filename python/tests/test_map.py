"""Maps: every loader, host geometry, JSON round trip, light lists; errors
name the file and the fault."""
import numpy as np
import pytest
from conftest import MAPS

import citra
from citra import CitraError, Status


@pytest.mark.parametrize("name, lights", [("tiny.net.xml", 14), ("tiny.osm", None), ("tiny.json", 2)])
def test_each_format_loads_by_its_file_name(lib_available, name, lights):
    m = citra.Map.load(MAPS / name)
    assert m.bounds.min_x < m.bounds.max_x and m.bounds.min_y < m.bounds.max_y
    assert len(m.light_ids) == len(set(m.light_ids))
    if lights is not None:
        assert len(m.light_ids) == lights


@pytest.mark.parametrize("name", ["tiny.net.xml", "tiny.osm", "lanes.json"])
def test_gzipped_maps_load_by_the_name_before_gz(lib_available, name):
    plain, gz = citra.Map.load(MAPS / name), citra.Map.load(MAPS / f"{name}.gz")
    assert gz.light_ids == plain.light_ids and tuple(gz.bounds) == tuple(plain.bounds)


def test_json_map_lists_its_lights(lib_available):
    assert citra.Map.load(MAPS / "tiny.json").light_ids == ["west", "north"]


def test_format_can_be_named(lib_available, tmp_path):
    copy = tmp_path / "junction.xml"
    copy.write_bytes((MAPS / "tiny.net.xml").read_bytes())
    with pytest.raises(CitraError) as e:
        citra.Map.load(copy)
    assert e.value.status == Status.INVALID_ARGUMENT and "unknown map format" in e.value.message
    assert citra.Map.load(copy, format="sumo").light_ids == citra.Map.load(MAPS / "tiny.net.xml").light_ids


@pytest.mark.parametrize("name", ["bad_truncated.net.xml", "bad_truncated.osm", "bad_truncated.json",
                                  "bad_unknown_field.json", "bad_truncated.net.xml.gz"])
def test_malformed_maps_are_map_format_errors(lib_available, name):
    with pytest.raises(CitraError) as e:
        citra.Map.load(MAPS / name)
    assert e.value.status == Status.MAP_FORMAT and name in e.value.message


def test_missing_file_is_an_io_error(lib_available, tmp_path):
    with pytest.raises(CitraError) as e:
        citra.Map.load(tmp_path / "nowhere.net.xml")
    assert e.value.status == Status.IO and "No such file" in e.value.message


def test_left_handed_maps_are_mirrored(lib_available):
    right = citra.Map.load(MAPS / "tiny.json")
    left = citra.Map.load(MAPS / "tiny.json", left_handed=True)
    assert left.bounds.min_y == pytest.approx(-right.bounds.max_y)
    assert left.bounds.max_y == pytest.approx(-right.bounds.min_y)


def test_junctions_from_lanes_draws_less_of_a_sumo_junction(lib_available):
    """tiny.net.xml's junction C at (60, 60): its polygon covers the corners
    between the turning lanes; drawn by its internal lanes it does not."""
    def drivable(m):
        scene = citra.Scene(m)
        car = scene.add_agent([60.0, 60.0, 0.0, 0.0])
        return float(scene.render_birdview(car)[0].sum())
    polygon = drivable(citra.Map.load(MAPS / "tiny.net.xml"))
    lanes = drivable(citra.Map.load(MAPS / "tiny.net.xml", junctions_from_lanes=True))
    assert 0.5 * polygon < lanes < polygon


def crossing():
    """Two crossing 14 m roads with stop lines under lights "west" and "east"
    (examples_c/minimal.c's junction)."""
    return citra.Map.from_geometry(
        polygons=[[(-100, -7), (100, -7), (100, 7), (-100, 7)], [(-7, -100), (7, -100), (7, 100), (-7, 100)]],
        boundaries=[([(-100, 0), (-7, 0)], citra.BoundaryKind.SOLID), ([(7, 0), (100, 0)], citra.BoundaryKind.DASHED)],
        stop_lines=[citra.StopLine((-8, -7), (-8, 0), (1, 0), "west"), citra.StopLine((8, 0), (8, 7), (-1, 0), "east")])


def test_geometry_maps_and_the_json_round_trip(lib_available, tmp_path):
    m = crossing()
    assert m.light_ids == ["west", "east"]
    assert tuple(m.bounds) == pytest.approx((-100, -100, 100, 100))
    m.save_json(tmp_path / "crossing.json")
    again = citra.Map.load(tmp_path / "crossing.json")
    assert again.light_ids == m.light_ids and tuple(again.bounds) == pytest.approx(tuple(m.bounds))


def two_way_road(lanes=True):
    """A 100 m road, 7 m wide: an eastbound lane in two parts (y = 1.75) and a
    westbound one (y = 5.25), with a give-way line across the eastbound lane at x = 60."""
    east_a = citra.LaneGeometry([(0, 1.75), (50, 1.75)], 3.5, successors=(1,), speed_limit=13.9, id="east_a")
    east_b = citra.LaneGeometry([(50, 1.75), (100, 1.75)], 3.5, id="east_b")
    west = citra.LaneGeometry([(100, 5.25), (0, 5.25)], 3.5)
    return citra.Map.from_geometry(
        polygons=[[(0, 0), (100, 0), (100, 7), (0, 7)]],
        boundaries=[([(0, 3.5), (100, 3.5)], citra.BoundaryKind.SOLID)],
        lanes=[east_a, east_b, west] if lanes else (),
        yield_lines=[citra.YieldLine((60, 0), (60, 3.5), (1, 0), 0.5)])


def test_geometry_lanes_reach_routes_and_the_default_models_lane_planes(lib_available):
    m = two_way_road()
    assert m.lane_count == 3
    assert [m.lane(i).id for i in range(3)] == ["east_a", "east_b", "2"]
    assert m.lane(0).successors == (1,) and m.lane(1).predecessors == (0,) and m.lane(0).speed_limit == 13.9
    assert np.isnan(m.lane(2).speed_limit)
    model = citra.Model.default()
    against = model.info.raster.channels.index("oncoming_lanes")

    def planes(road):
        with citra.Scene(road, model) as sc:
            car = sc.add_agent((20.0, 1.75, 0.0, 8.0))
            return sc.render_birdview(car)
    with_lanes, without = planes(m), planes(two_way_road(lanes=False))
    # The westbound lane runs against an eastbound car: the default model sees it only when the host gives lanes.
    assert with_lanes[against].max() > 0.9 and without[against].max() == 0.0
    assert np.array_equal(np.delete(with_lanes, against, 0), np.delete(without, against, 0))
    with pytest.raises(CitraError) as e:
        citra.Map.from_geometry(polygons=[[(0, 0), (100, 0), (100, 7)]],
                                lanes=[citra.LaneGeometry([(0, 1), (50, 1)], 3.5, successors=(4,))])
    assert e.value.status == Status.MAP_FORMAT and "lane 0 ('0') refers to lane 4 of 1" in e.value.message
    with pytest.raises(CitraError) as e:
        citra.Map.from_geometry(polygons=[[(0, 0), (100, 0), (100, 7)]],
                                lanes=[citra.LaneGeometry([(0, 1), (50, 1)], 3.5, left=-1)])
    assert e.value.status == Status.INVALID_ARGUMENT and "lane 0 left is -1" in e.value.message
    with pytest.raises(CitraError) as e:
        citra.Map.from_geometry(polygons=[[(0, 0), (100, 0), (100, 7)]], yield_lines=[((0, 0), (0, 1), (1, 0), 0.0)])
    assert "yield line 0 share is 0" in e.value.message


def test_triangles_make_drivable_area(lib_available):
    tri = citra.Map.from_geometry(triangles=[[(0, 0), (50, 0), (50, 50)], [(0, 0), (50, 50), (0, 50)]])
    with citra.Scene(tri) as sc:
        inside = sc.add_agent((25.0, 25.0, 0.0, 0.0), mode=citra.ControlMode.HOST)
        outside = sc.add_agent((90.0, 25.0, 0.0, 0.0), mode=citra.ControlMode.HOST)
        sc.step()
        assert not sc.agent(inside).off_road and sc.agent(outside).off_road


def test_bad_geometry_is_refused_naming_the_element(lib_available):
    with pytest.raises(CitraError) as e:
        citra.Map.from_geometry(polygons=[[(0, 0), (1, 0)]])        # two points are no polygon
    assert e.value.status in (Status.INVALID_ARGUMENT, Status.MAP_FORMAT) and "polygon" in e.value.message
    with pytest.raises(CitraError) as e:
        citra.Map.from_geometry(polygons=[[(0, 0, 0), (1, 0, 0), (1, 1, 0)]])
    assert e.value.status == Status.INVALID_ARGUMENT and "[n, 2]" in e.value.message


def test_light_mapping_finds_each_map_light_in_another_list(lib_available):
    m = crossing()
    assert m.light_mapping(["east", "north", "west"]).tolist() == [2, 0]
    assert m.light_mapping([]).tolist() == [-1, -1]
    assert m.light_mapping(np.array(["west"])).dtype == np.int64


def test_fit_view_shows_the_whole_map_in_the_picture(lib_available):
    m = citra.Map.load(MAPS / "tiny.net.xml")
    v = m.fit_view(300, 200, margin=5)
    b = m.bounds
    assert v["width"] == 300 and v["height"] == 200
    assert v["center"] == pytest.approx(((b.min_x + b.max_x) / 2, (b.min_y + b.max_y) / 2))
    mpp = v["meters_per_pixel"]
    assert (b.max_x - b.min_x) / mpp <= 290 + 1e-9 and (b.max_y - b.min_y) / mpp <= 190 + 1e-9
    img = citra.Scene(m).render_topdown(**v)
    assert img.shape == (200, 300, 4)
    assert (img[:4, :, :3] == (34, 40, 34)).all() and (img[:, :4, :3] == (34, 40, 34)).all()   # the margin
    assert (img[5:-5, 5:-5, :3] != (34, 40, 34)).any(axis=-1).sum() > 1000                   # the map
    part = m.fit_view(100, 100, region=(0, 0, 50, 20))
    assert part["center"] == (25.0, 10.0) and part["meters_per_pixel"] == 0.5
    with pytest.raises(CitraError) as e:
        m.fit_view(100, 100, region=(1, 1, 1, 1))
    assert e.value.status == Status.INVALID_ARGUMENT and "single point" in e.value.message


def test_light_programs_load_onto_a_lanelet2_map(lib_available, tmp_path):
    m = citra.Map.load(MAPS / "tiny.osm", left_handed=True)
    assert m.light_program_count == 0 and m.light_program_of(0) is None
    assert list(m.light_states_at(0.0)) == [citra.LightState.OFF]           # Lanelet2 lights start off
    own = m.load_light_programs(MAPS / "tiny_programs.json")
    assert own.light_program_count == 1 and own.light_program_of(0) == 0 and m.light_program_count == 0
    assert [int(own.light_states_at(t)[0]) for t in (0.0, 25.0, 28.0, 55.0)] == [
        citra.LightState.GREEN, citra.LightState.YELLOW, citra.LightState.RED, citra.LightState.GREEN]
    tds = m.load_light_programs(MAPS / "tiny_traffic_light_controller.json", left_handed=True, offsets=[2.0, 0.0])
    assert tds.light_program_count == 2 and int(tds.light_states_at(0.0)[0]) == citra.LightState.GREEN
    tds.save_light_programs(tmp_path / "p.json")
    back = m.load_light_programs(tmp_path / "p.json")
    assert all((back.light_states_at(t) == tds.light_states_at(t)).all() for t in np.arange(0.0, 60.0, 0.5))
    with citra.Scene(tds) as sc:
        sc.run_light_programs(True)           # runs on a Lanelet2 map now
        sc.step()
    with pytest.raises(CitraError) as e:
        citra.Map.load(MAPS / "tiny.net.xml").load_light_programs(MAPS / "tiny_programs.json")
    assert e.value.status == Status.MAP_FORMAT and "has no light '100'" in e.value.message
