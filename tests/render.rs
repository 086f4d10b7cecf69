//! Birdview pixels on known scenes.

mod common;

use citra::geometry::{OrientedBox, Vec2};
use citra::map::LightState;
use citra::render::tiles::TileCache;
use citra::render::{render_birdview, BirdviewInput, Channel, RasterSpec};

fn spec() -> RasterSpec {
    RasterSpec::standard()
}

/// The standard raster with one more plane after its own.
fn standard_plus(name: &str) -> RasterSpec {
    let standard = spec();
    let mut names = standard.channel_names();
    names.push(name.into());
    RasterSpec::new(standard.width, standard.height, standard.meters_per_pixel, standard.ego_col, standard.ego_row, &names).unwrap()
}

fn plane<'a>(spec: &RasterSpec, out: &'a [f32], ch: Channel) -> &'a [f32] {
    let k = spec.channels.iter().position(|c| *c == ch).unwrap();
    &out[k * spec.plane_len()..(k + 1) * spec.plane_len()]
}

fn at(spec: &RasterSpec, p: &[f32], col: usize, row: usize) -> f32 {
    p[row * spec.width as usize + col]
}

fn ego(x: f64, y: f64, heading: f64) -> OrientedBox {
    OrientedBox { center: Vec2::new(x, y), heading, length: 4.8, width: 1.8 }
}

#[test]
fn ego_box_lands_on_expected_pixels() {
    let map = common::junction();
    let s = spec();
    let mut out = vec![0.0; s.len()];
    let input = BirdviewInput { map: &map, tiles: &TileCache::default(), ego: ego(-50.0, -3.5, 0.0), others: &[], waypoint: None, waypoint_radius: 2.0, light_states: &[LightState::Off] };
    render_birdview(&s, &input, &mut out);
    let e = plane(&s, &out, Channel::Ego);
    // 4.8 m x 1.8 m at 0.6 m/px: 8 rows x 3 columns centred on (32, 44).
    let total: f32 = e.iter().sum();
    assert!((total - 24.0).abs() < 0.01, "ego area {total}");
    assert_eq!(at(&s, e, 31, 44), 1.0);
    assert_eq!(at(&s, e, 32, 40), 1.0);
    assert_eq!(at(&s, e, 32, 39), 0.0);
    assert_eq!(at(&s, e, 32, 48), 0.0);
    // The front third is at the top (heading up).
    let f = plane(&s, &out, Channel::AgentFronts);
    assert!(at(&s, f, 32, 40) > 0.9);
    assert_eq!(at(&s, f, 32, 46), 0.0);
}

#[test]
fn rotation_puts_the_heading_up() {
    let map = common::junction();
    let s = spec();
    // The ego faces north on the north-south road; an agent 12 m north of it
    // must appear 20 pixels straight above the ego, whatever the heading.
    for heading in [std::f64::consts::FRAC_PI_2, 0.3, -2.0] {
        let e = ego(0.0, -50.0, heading);
        let ahead = e.center + Vec2::from_angle(heading) * 12.0;
        let other = [OrientedBox { center: ahead, heading, length: 1.2, width: 1.2 }];
        let mut out = vec![0.0; s.len()];
        let input = BirdviewInput { map: &map, tiles: &TileCache::default(), ego: e, others: &other, waypoint: Some(e.center + Vec2::from_angle(heading + std::f64::consts::FRAC_PI_2) * 6.0), waypoint_radius: 2.0, light_states: &[LightState::Off] };
        render_birdview(&s, &input, &mut out);
        let o = plane(&s, &out, Channel::OtherAgents);
        assert_eq!(at(&s, o, 31, 24), 1.0, "heading {heading}");
        assert_eq!(at(&s, o, 32, 23), 1.0, "heading {heading}");
        let total: f32 = o.iter().sum();
        assert!((total - 4.0).abs() < 0.01, "{total}");
        // A waypoint 6 m to the left lands 10 px left of the ego: a disc of radius 3.33 px.
        let w = plane(&s, &out, Channel::Waypoint);
        assert_eq!(at(&s, w, 21, 44), 1.0);
        let area: f32 = w.iter().sum();
        let expected = std::f32::consts::PI * (2.0f32 / 0.6).powi(2);
        assert!((area - expected).abs() < 1.0, "{area} vs {expected}");
    }
}

#[test]
fn map_layers_follow_the_road() {
    let map = common::junction();
    let s = spec();
    let mut out = vec![0.0; s.len()];
    // Eastbound in the south lane (y = -3.5) far from the junction: the road
    // spans y in [-7, 7], i.e. 3.5 m to the right and 10.5 m to the left.
    let input = BirdviewInput { map: &map, tiles: &TileCache::default(), ego: ego(-100.0, -3.5, 0.0), others: &[], waypoint: None, waypoint_radius: 2.0, light_states: &[LightState::Off] };
    render_birdview(&s, &input, &mut out);
    let d = plane(&s, &out, Channel::DrivableArea);
    assert!(at(&s, d, 32, 10) > 0.99); // ahead, on the road
    assert!(at(&s, d, 36, 44) > 0.99); // 2.4 m to the right
    assert!(at(&s, d, 40, 44) < 0.01); // 5.1 m to the right: off road
    assert!(at(&s, d, 16, 44) > 0.99); // 9.3 m to the left
    assert!(at(&s, d, 12, 44) < 0.01); // 11.7 m to the left
    // The centre line is 3.5 m to the left: columns 26 (3.6 m) and 27.
    let b = plane(&s, &out, Channel::LaneBoundaries);
    let line = at(&s, b, 26, 44) + at(&s, b, 25, 44) + at(&s, b, 26, 44);
    assert!(line > 0.5, "{line}");
    assert!(at(&s, b, 32, 44) < 0.01);
}

#[test]
fn lights_draw_by_state() {
    let map = common::junction();
    let s = spec();
    let e = ego(-20.0, -3.5, 0.0);
    for (state, ch) in [(LightState::Red, Channel::LightRed), (LightState::Yellow, Channel::LightYellow), (LightState::Green, Channel::LightGreen)] {
        let mut out = vec![0.0; s.len()];
        let input = BirdviewInput { map: &map, tiles: &TileCache::default(), ego: e, others: &[], waypoint: None, waypoint_radius: 2.0, light_states: &[state] };
        render_birdview(&s, &input, &mut out);
        // The stop line at x = -8 is 12 m ahead: row 44 - 20 = 24.
        for c in Channel::STANDARD.iter().filter(|c| matches!(c, Channel::LightRed | Channel::LightYellow | Channel::LightGreen)) {
            let p = plane(&s, &out, *c);
            let v = at(&s, p, 33, 24);
            if *c == ch {
                assert!(v > 0.4, "{state:?} {v}");
            } else {
                assert_eq!(v, 0.0);
            }
        }
    }
    let mut out = vec![0.0; s.len()];
    let input = BirdviewInput { map: &map, tiles: &TileCache::default(), ego: e, others: &[], waypoint: None, waypoint_radius: 2.0, light_states: &[LightState::Off] };
    render_birdview(&s, &input, &mut out);
    for c in [Channel::LightRed, Channel::LightYellow, Channel::LightGreen] {
        assert!(plane(&s, &out, c).iter().all(|v| *v == 0.0));
    }
}

#[test]
fn far_outside_the_map_renders_empty_static_layers() {
    let map = common::junction();
    let s = spec();
    let mut out = vec![1.0; s.len()];
    let input = BirdviewInput { map: &map, tiles: &TileCache::default(), ego: ego(5.0e6, -3.0e6, 1.0), others: &[], waypoint: None, waypoint_radius: 2.0, light_states: &[LightState::Off] };
    render_birdview(&s, &input, &mut out);
    assert!(plane(&s, &out, Channel::DrivableArea).iter().all(|v| *v == 0.0));
    assert!(plane(&s, &out, Channel::Ego).iter().sum::<f32>() > 20.0);
}

/// The renderer owns the tile cache (the map knows nothing of it): every
/// scene on one map shares one, it outlives the scenes while the map lives,
/// and it goes with the map.
#[test]
fn scenes_on_one_map_share_its_tiles_and_the_tiles_go_with_the_map() {
    use citra::kinematics::State;
    use citra::scene::{AgentConfig, ControlMode, Scene, SceneConfig};
    let map = common::junction();
    let other_map = common::junction();
    let mut a = Scene::without_model(map.clone(), spec(), SceneConfig::default());
    let b = Scene::without_model(map.clone(), spec(), SceneConfig::default());
    let c = Scene::without_model(other_map.clone(), spec(), SceneConfig::default());
    let id = a.add_agent(AgentConfig::default(), State { x: -50.0, y: -3.5, heading: 0.0, speed: 0.0 }, ControlMode::Host).unwrap();
    let mut out = vec![0.0; spec().len()];
    a.render_birdview(id, &mut out).unwrap();
    let drawn = a.tiles_cached();
    assert!(drawn > 0);
    assert_eq!(b.tiles_cached(), drawn, "a second scene on the map sees the first one's tiles");
    assert_eq!(c.tiles_cached(), 0, "another map (even an equal one) has its own cache");
    // From another thread too.
    let m2 = map.clone();
    let seen = std::thread::spawn(move || Scene::without_model(m2, spec(), SceneConfig::default()).tiles_cached()).join().unwrap();
    assert_eq!(seen, drawn);
    drop((a, b));
    assert_eq!(Scene::without_model(map.clone(), spec(), SceneConfig::default()).tiles_cached(), drawn, "kept while the map lives");
    let cache = TileCache::for_map(&map);
    drop(map);
    TileCache::release_unused();
    assert_eq!(std::sync::Arc::strong_count(&cache), 1, "the map is gone: the renderer let go of its tiles");
    drop((c, other_map));
}

/// Cars on a 2.5 m grid around (cx, cy), nudged so that no two lie at the
/// same distance from it: `n` boxes, the nearest first.
fn crowd(cx: f64, cy: f64, n: usize) -> Vec<OrientedBox> {
    let mut v: Vec<OrientedBox> = (-20..=20)
        .flat_map(|i: i32| (-20..=20).map(move |j: i32| (i, j)))
        .filter(|&(i, j)| (i, j) != (0, 0))
        .map(|(i, j)| {
            let nudge = 0.011 * ((i * 7 + j * 13).rem_euclid(17)) as f64 + 0.0007 * (i + 21) as f64;
            OrientedBox { center: Vec2::new(cx + 2.5 * i as f64 + nudge, cy + 2.5 * j as f64), heading: 0.3, length: 4.5, width: 1.9 }
        })
        .collect();
    v.sort_by(|a, b| {
        let (da, db) = ((a.center.x - cx).hypot(a.center.y - cy), (b.center.x - cx).hypot(b.center.y - cy));
        da.total_cmp(&db).then(a.center.x.total_cmp(&b.center.x)).then(a.center.y.total_cmp(&b.center.y))
    });
    v.truncate(n);
    v
}

#[test]
fn a_view_draws_at_most_the_nearest_64_other_agents() {
    use citra::render::MAX_DRAWN_AGENTS;
    let map = common::junction();
    let s = spec();
    let (cx, cy) = (-50.0, -3.5);
    let render = |others: &[OrientedBox]| {
        let mut out = vec![0.0; s.len()];
        let input = BirdviewInput { map: &map, tiles: &TileCache::default(), ego: ego(cx, cy, 0.0), others, waypoint: None, waypoint_radius: 2.0, light_states: &[LightState::Off] };
        render_birdview(&s, &input, &mut out);
        out
    };
    // 400 overlapping cars in view (a benchmark crowd): the picture is that of the 64 nearest,
    // whatever order the host lists them in (taking the first 64 listed would differ)
    let all = crowd(cx, cy, 400);
    assert_eq!(MAX_DRAWN_AGENTS, 64);
    let nearest = render(&all[..MAX_DRAWN_AGENTS]);
    let mut shuffled = all.clone();
    shuffled.reverse();
    shuffled.rotate_left(77);
    assert_eq!(render(&shuffled), nearest);
    assert_eq!(render(&all[..MAX_DRAWN_AGENTS + 40]), nearest);
    // at or under the cap nothing is left out: 64 in view draw as 64, and boxes
    // out of view (here 300 m away) change nothing
    let mut with_far = all[..MAX_DRAWN_AGENTS].to_vec();
    with_far.extend(crowd(cx + 300.0, cy, 200));
    assert_eq!(render(&with_far), nearest);
    let fewer = render(&all[..30]);
    assert_ne!(fewer, nearest);
    let mut fewer_far = all[..30].to_vec();
    fewer_far.extend(crowd(cx + 300.0, cy, 200));
    assert_eq!(render(&fewer_far), fewer);
}

/// The junction map with two lanes: eastbound along y = -3.5 through the
/// junction, and a left turn from it into the northbound lane x = 3.5.
fn junction_with_lanes() -> std::sync::Arc<citra::map::Map> {
    use citra::map::{Lane, LoadOptions, Map};
    let mut parts = common::junction_parts();
    let lane = |id: &str, centre: Vec<Vec2>| Lane { id: id.into(), centre, width: 3.5, speed_limit: None, successors: vec![], left: None, right: None };
    let turn: Vec<Vec2> = (0..=16).map(|k| {
        let a = -std::f64::consts::FRAC_PI_2 + std::f64::consts::FRAC_PI_2 * k as f64 / 16.0;
        Vec2::new(-7.0 + 10.5 * a.cos(), 7.0 + 10.5 * a.sin())
    }).collect();
    parts.lanes = vec![lane("east", vec![Vec2::new(-200.0, -3.5), Vec2::new(200.0, -3.5)]), lane("turn", turn)];
    std::sync::Arc::new(Map::new(parts, "junction with lanes", &LoadOptions::default()).unwrap())
}

#[test]
fn lane_centres_plane_shows_the_centre_lines_and_leaves_the_others_alone() {
    let map = junction_with_lanes();
    let standard = spec();
    let s = standard_plus("lane_centres");
    let tiles = TileCache::default();
    let input = BirdviewInput { map: &map, tiles: &tiles, ego: ego(-50.0, -3.5, 0.0), others: &[], waypoint: None, waypoint_radius: 2.0, light_states: &[LightState::Off] };
    let mut out = vec![0.0; s.len()];
    render_birdview(&s, &input, &mut out);
    let c = plane(&s, &out, Channel::LaneCentres);
    // The ego drives on the centre line (column 32.0, between pixels 31 and
    // 32): a line one pixel wide covers one pixel's worth of the two (how
    // much of each depends on where the texels fall), in every row.
    for row in [2, 20, 44, 60] {
        let (l, r) = (at(&s, c, 31, row), at(&s, c, 32, row));
        assert!((l + r - 1.0).abs() < 0.06 && l > 0.2 && r > 0.2, "row {row}: {l} {r}");
        assert_eq!(at(&s, c, 26, row), 0.0);
        assert_eq!(at(&s, c, 38, row), 0.0);
    }
    // The standard planes are those of the standard raster.
    let mut plain = vec![0.0; standard.len()];
    render_birdview(&standard, &input, &mut plain);
    assert_eq!(&out[..standard.len()], &plain[..]);
    // Near the junction the left turn shows: ahead of an ego 8 m before the
    // junction, pixels to the left of its lane light up where no paint is.
    let input = BirdviewInput { ego: ego(-15.0, -3.5, 0.0), ..input };
    render_birdview(&s, &input, &mut out);
    let c = plane(&s, &out, Channel::LaneCentres);
    let turn: f32 = (0..30).flat_map(|row| (0..26).map(move |col| (row, col))).map(|(row, col)| at(&s, c, col, row)).sum();
    assert!(turn > 5.0, "the turn's centre line covers {turn} pixels left of the lane");
    let b = plane(&s, &out, Channel::LaneBoundaries);
    let paint: f32 = (0..30).flat_map(|row| (0..26).map(move |col| (row, col))).map(|(row, col)| at(&s, b, col, row)).sum();
    assert!(paint < turn, "{paint} of paint there");
}

#[test]
fn a_long_lane_drawn_in_pieces_is_one_line_and_a_raster_may_hold_only_lane_centres() {
    use citra::map::{Lane, LoadOptions, Map};
    let mut parts = common::junction_parts();
    // 300 points 0.5 m apart: five index pieces of 64 segments (and a sixth), all in view.
    let centre: Vec<Vec2> = (0..300).map(|k| Vec2::new(-120.0 + 0.5 * k as f64, -3.5)).collect();
    parts.lanes = vec![Lane { id: "long".into(), centre, width: 3.5, speed_limit: None, successors: vec![], left: None, right: None }];
    let map = std::sync::Arc::new(Map::new(parts, "long lane", &LoadOptions::default()).unwrap());
    let s = RasterSpec::new(64, 64, 0.6, 32.0, 44.0, &["lane_centres".to_string()]).unwrap();
    let tiles = TileCache::default();
    // The pieces end at x = -120 + 32 k m; an ego at x = -62 facing east sees x = -88 .. -36.
    let input = BirdviewInput { map: &map, tiles: &tiles, ego: ego(-62.0, -3.5, 0.0), others: &[], waypoint: None, waypoint_radius: 2.0, light_states: &[LightState::Off] };
    let mut out = vec![0.0; s.len()];
    render_birdview(&s, &input, &mut out);
    for row in 0..64 {
        let across: f32 = (26..38).map(|col| at(&s, &out, col, row)).sum();
        assert!((across - 1.0).abs() < 0.06, "row {row}: {across}");
    }
    // The lane ends at x = 29.5: an ego beyond it sees nothing.
    let input = BirdviewInput { ego: ego(100.0, -3.5, 0.0), ..input };
    render_birdview(&s, &input, &mut out);
    assert!(out.iter().all(|v| *v == 0.0));
}

/// A two-way road along y = 0: an eastbound lane at y = -3.5, a westbound one at y = +3.5 (3.5 m wide each).
fn two_way_road() -> std::sync::Arc<citra::map::Map> {
    use citra::map::{Lane, LoadOptions, Map};
    let mut parts = common::junction_parts();
    let lane = |id: &str, centre: Vec<Vec2>| Lane { id: id.into(), centre, width: 3.5, speed_limit: None, successors: vec![], left: None, right: None };
    parts.lanes = vec![
        lane("east", vec![Vec2::new(-200.0, -3.5), Vec2::new(200.0, -3.5)]),
        lane("west", vec![Vec2::new(200.0, 3.5), Vec2::new(-200.0, 3.5)]),
    ];
    std::sync::Arc::new(Map::new(parts, "two-way road", &LoadOptions::default()).unwrap())
}

#[test]
fn oncoming_lanes_planes_show_the_lane_against_the_ego_whatever_its_heading() {
    // Where no lanes overlap, the plane of the last-drawn lane and the net one agree.
    for channel in [Channel::OncomingLanes, Channel::OncomingLanesNet] {
        oncoming_plane_on_a_two_way_road(channel);
    }
}

fn oncoming_plane_on_a_two_way_road(channel: Channel) {
    let map = two_way_road();
    let standard = spec();
    let s = standard_plus(channel.name());
    let tiles = TileCache::default();
    let render = |e: OrientedBox| {
        let input = BirdviewInput { map: &map, tiles: &tiles, ego: e, others: &[], waypoint: None, waypoint_radius: 2.0, light_states: &[LightState::Off] };
        let mut out = vec![0.0; s.len()];
        render_birdview(&s, &input, &mut out);
        let mut plain = vec![0.0; standard.len()];
        render_birdview(&standard, &input, &mut plain);
        assert_eq!(&out[..standard.len()], &plain[..], "the standard planes are those of the standard raster");
        out
    };
    // The lane 7 m to the ego's left (11.7 pixels) runs against it, its own lane not, on either lane.
    for e in [ego(-50.0, -3.5, 0.0), ego(40.0, 3.5, std::f64::consts::PI), ego(-50.0, -3.5, 0.02)] {
        let out = render(e);
        let o = plane(&s, &out, channel);
        for row in [4, 30, 44, 60] {
            assert!(at(&s, o, 20, row) > 0.97, "{e:?} row {row}: the oncoming lane shows {}", at(&s, o, 20, row));
            assert!(at(&s, o, 32, row) < 0.01 && at(&s, o, 31, row) < 0.01, "{e:?} row {row}: its own lane");
            assert_eq!(at(&s, o, 2, row), 0.0, "{e:?} row {row}: beyond the road");
            assert_eq!(at(&s, o, 60, row), 0.0, "{e:?} row {row}: beyond the road");
        }
        // The lane edge lies 5.25 m (8.75 pixels) left of the ego: the plane rises there, within two pixels.
        assert!(at(&s, o, 25, 30) < 0.05 && at(&s, o, 22, 30) > 0.95, "{e:?}: {} {}", at(&s, o, 25, 30), at(&s, o, 22, 30));
    }
    // Across the road (heading north) neither lane opposes the ego; heading 135 degrees, the eastbound one does by cos 45.
    let across = render(ego(-50.0, -3.5, std::f64::consts::FRAC_PI_2));
    assert!(plane(&s, &across, channel).iter().all(|v| *v < 0.02));
    let slanted = render(ego(-50.0, -3.5, 0.75 * std::f64::consts::PI));
    let o = plane(&s, &slanted, channel);
    let v = at(&s, o, 32, 44);
    assert!((v - std::f32::consts::FRAC_1_SQRT_2).abs() < 0.02, "under the ego: {v}");
    // A map without lanes has an empty plane.
    let input = BirdviewInput { map: &common::junction(), tiles: &TileCache::default(), ego: ego(-50.0, -3.5, 0.0), others: &[], waypoint: None, waypoint_radius: 2.0, light_states: &[LightState::Off] };
    let mut out = vec![0.0; s.len()];
    render_birdview(&s, &input, &mut out);
    assert!(plane(&s, &out, channel).iter().all(|v| *v == 0.0));
}

#[test]
fn net_oncoming_plane_keeps_the_egos_own_lane_clear_where_other_lanes_lie_over_it() {
    use citra::map::{Lane, LoadOptions, Map};
    let mut parts = common::junction_parts();
    let lane = |id: &str, centre: Vec<Vec2>| Lane { id: id.into(), centre, width: 3.5, speed_limit: None, successors: vec![], left: None, right: None };
    // The ego's eastbound lane; a lane at 225 degrees crossing it 6 m ahead of the ego (as a
    // junction's left turn from the other side would), and a westbound one lying right on it
    // 5-15 m behind the ego (opposite connectors overlapping): both drawn after the ego's lane.
    parts.lanes = vec![
        lane("east", vec![Vec2::new(-100.0, -3.5), Vec2::new(100.0, -3.5)]),
        lane("crossing", vec![Vec2::new(21.0, 11.5), Vec2::new(-9.0, -18.5)]),
        lane("back", vec![Vec2::new(-5.0, -3.5), Vec2::new(-15.0, -3.5)]),
    ];
    let map = std::sync::Arc::new(Map::new(parts, "overlapping lanes", &LoadOptions::default()).unwrap());
    let s = standard_plus("oncoming_lanes_net");
    let tiles = TileCache::default();
    let input = BirdviewInput { map: &map, tiles: &tiles, ego: ego(0.0, -3.5, 0.0), others: &[], waypoint: None, waypoint_radius: 2.0, light_states: &[LightState::Off] };
    let mut out = vec![0.0; s.len()];
    render_birdview(&s, &input, &mut out);
    let o = plane(&s, &out, Channel::OncomingLanesNet);
    // Pixel (col, row) lies (43.5 - row) 0.6 m ahead of the ego and (31.5 - col) 0.6 m left of it.
    for (col, row) in [(31, 33), (32, 34), (31, 60), (32, 59), (32, 44)] {
        assert!(at(&s, o, col, row) < 0.02, "the ego's own lane at ({col}, {row}): {}", at(&s, o, col, row));
    }
    // Away from the ego's lane the crossing lane opposes it by cos 45 degrees: 14 m ahead, 8 m left.
    let v = at(&s, o, 18, 20);
    assert!((v - std::f32::consts::FRAC_1_SQRT_2).abs() < 0.03, "the crossing lane alone: {v}");
    // An ego going west on the eastbound lane has it against it, except where the westbound one cancels it.
    let input = BirdviewInput { ego: ego(30.0, -3.5, std::f64::consts::PI), ..input };
    render_birdview(&s, &input, &mut out);
    let o = plane(&s, &out, Channel::OncomingLanesNet);
    assert!(at(&s, o, 32, 44) > 0.97, "under a wrong-way ego: {}", at(&s, o, 32, 44));
    // The westbound piece lies 35-45 m ahead of it (rows -15 .. -31): beyond the view; 20 m ahead, the lane alone.
    assert!(at(&s, o, 32, 10) > 0.97);
}
