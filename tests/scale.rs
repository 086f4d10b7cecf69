//! Large scenes (issue 15): the neighbour grid finds the agents a scan
//! finds, batches of birdviews equal single ones, and a step of more agents
//! than one model chunk gives what one call for all of them gives.

mod common;

use citra::kinematics::{self, Action, State};
use citra::model::StepInputs;
use citra::scene::{noise, AgentConfig, ControlMode, Scene, SceneConfig, MODEL_CHUNK};

/// `n` agents on the junction's roads, some bunched up, headings along them.
fn crowd(s: &mut Scene, n: usize, mode: ControlMode) -> Vec<u64> {
    (0..n)
        .map(|i| {
            let t = (i as f64 * 0.61803).fract();
            let st = if i % 2 == 0 {
                State { x: -190.0 + 380.0 * t * t, y: -3.5 + (i % 3) as f64, heading: 0.0, speed: 3.0 + (i % 5) as f64 }
            } else {
                State { x: 3.5 - (i % 3) as f64, y: -60.0 + 120.0 * t, heading: std::f64::consts::FRAC_PI_2 + 0.1 * t, speed: 2.0 }
            };
            s.add_agent(AgentConfig::default(), st, mode).unwrap()
        })
        .collect()
}

#[test]
fn a_batch_of_birdviews_equals_single_ones() {
    let model = common::fixture_model();
    let mut s = Scene::new(common::junction(), model.clone(), SceneConfig { seed: 3 });
    let ids = crowd(&mut s, 400, ControlMode::Host);
    let px = s.raster().len();
    let mut batch = vec![0f32; ids.len() * px];
    s.render_birdviews(&ids, &mut batch).unwrap();
    let mut one = vec![0f32; px];
    let mut drawn = 0;
    for (k, id) in ids.iter().enumerate() {
        s.render_birdview(*id, &mut one).unwrap();
        assert!(one == batch[k * px..(k + 1) * px], "agent {id}");
        drawn += one[2 * 4096..3 * 4096].iter().any(|v| *v > 0.0) as usize;
    }
    assert!(drawn > 300, "other agents are in most views: {drawn}");
    assert!(s.render_birdviews(&ids, &mut batch[1..]).is_err());
    assert!(s.render_birdviews(&[ids[0], 999_999], &mut batch[..2 * px]).is_err());
}

#[test]
fn a_crowded_batch_of_birdviews_equals_single_ones() {
    // 600 cars on 20 m x 20 m, overlapping by the dozen: every view has far
    // more than 64 cars within the distance the image surely shows, so the
    // batch gathers only those (the single view scans everything in reach):
    // the pictures must still be the same, bit for bit.
    let model = common::fixture_model();
    let mut s = Scene::new(common::junction(), model.clone(), SceneConfig { seed: 4 });
    let ids: Vec<u64> = (0..600)
        .map(|i| {
            let (u, v) = ((i as f64 * 0.61803).fract(), (i as f64 * 0.41421).fract());
            let st = State { x: -10.0 + 20.0 * u, y: -10.0 + 20.0 * v, heading: 6.283 * ((i as f64 * 0.2718).fract()), speed: 1.0 };
            s.add_agent(AgentConfig::default(), st, ControlMode::Host).unwrap()
        })
        .collect();
    assert!(s.raster().sure_radius() > 4.0, "the crowd is dense enough for the fast path");
    let px = s.raster().len();
    let mut batch = vec![0f32; ids.len() * px];
    s.render_birdviews(&ids, &mut batch).unwrap();
    let mut one = vec![0f32; px];
    for (k, id) in ids.iter().enumerate() {
        s.render_birdview(*id, &mut one).unwrap();
        assert!(one == batch[k * px..(k + 1) * px], "agent {id}");
    }
}

#[test]
fn a_chunked_step_equals_one_model_call_for_all() {
    let model = common::fixture_model();
    let n = MODEL_CHUNK + 300;
    let mut s = Scene::new(common::junction(), model.clone(), SceneConfig { seed: 5 });
    let ids = crowd(&mut s, n, ControlMode::Model);
    let before: Vec<State> = ids.iter().map(|id| s.agent(*id).unwrap().state).collect();
    // What the step must do, with one model call for every agent.
    let spec = &model.spec;
    let (px, r, z) = (s.raster().len(), spec.recurrent_size, spec.latent_size);
    let mut bv = vec![0f32; n * px];
    s.render_birdviews(&ids, &mut bv).unwrap();
    let mut lat = vec![0f32; n * z];
    for (k, id) in ids.iter().enumerate() {
        noise::latent_noise(5, *id, 0, &mut lat[k * z..(k + 1) * z]);
    }
    let speed: Vec<f32> = before.iter().map(|st| st.speed as f32).collect();
    let zeros = vec![0f32; n];
    let h = vec![0f32; n * r];
    let out = model.run(&StepInputs { n, birdview: &bv, recurrent_state: &h, latent_noise: &lat, speed: &speed, target_speed: &zeros, target_speed_mask: &zeros }).unwrap();
    drop(bv);
    let timings = s.step().unwrap();
    assert_eq!(timings.model_agents, n);
    let cfg = AgentConfig::default();
    for (k, id) in ids.iter().enumerate() {
        let action = spec.limits.clamp(Action { acceleration: out.action[2 * k] as f64, steering: out.action[2 * k + 1] as f64 });
        let want = kinematics::step(before[k], action, cfg.rear_axle_offset, s.rules().dt, spec.limits.max_speed);
        let got = s.agent(*id).unwrap().state;
        // Batch composition may change ONNX Runtime's float rounding a little.
        for (a, b) in [(got.x, want.x), (got.y, want.y), (got.heading, want.heading), (got.speed, want.speed)] {
            assert!((a - b).abs() < 1e-4, "agent {id}: {got:?} vs {want:?}");
        }
        let hk = &out.next_recurrent_state[k * r..(k + 1) * r];
        assert!(s.recurrent_state(*id).unwrap().iter().zip(hk).all(|(a, b)| (a - b).abs() < 1e-4));
    }
}

/// A SUMO net of one straight two-lane road along x from 0 to `length` m
/// whose lanes have `points` shape points each.
fn straight_net(length: f64, points: usize) -> String {
    let shape = |y: f64| (0..points).map(|i| format!("{:.3},{y:.2}", length * i as f64 / (points - 1) as f64)).collect::<Vec<_>>().join(" ");
    format!(
        r#"<net version="1.20"><location netOffset="0,0" convBoundary="0,0,{length},10" origBoundary="0,0,{length},10" projParameter="!"/>
<edge id="e" from="a" to="b" priority="1"><lane id="e_0" index="0" speed="13.9" length="{length}" shape="{}"/><lane id="e_1" index="1" speed="13.9" length="{length}" shape="{}"/></edge>
</net>"#,
        shape(-1.6),
        shape(1.6)
    )
}

#[test]
fn a_lane_of_200000_points_is_split_and_renders_like_a_two_point_one() {
    let dir = std::env::temp_dir().join(format!("citra-scale-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let load = |points: usize| {
        let p = dir.join(format!("long{points}.net.xml"));
        std::fs::write(&p, straight_net(2000.0, points)).unwrap();
        std::sync::Arc::new(citra::map::sumo::load_file(&p, &Default::default()).unwrap())
    };
    let (long, short) = (load(200_000), load(2));
    std::fs::remove_dir_all(&dir).ok();
    // Each of the two lanes in pieces of MAX_ITEM_POINTS points (less the
    // shared segment), the lines likewise.
    let pieces = 200_000 / citra::map::MAX_ITEM_POINTS;
    assert!(long.drivable.len() >= 2 * pieces, "the lanes were split: {}", long.drivable.len());
    assert!(long.drivable.iter().all(|p| p.len() <= 2 * citra::map::MAX_ITEM_POINTS));
    // Dashed pieces run on to a multiple of 6 m: 600 more points of 1 cm.
    assert!(long.boundaries.len() >= 3 * pieces, "{}", long.boundaries.len());
    let most = long.boundaries.iter().map(|b| b.points.len()).max().unwrap();
    assert!(most <= citra::map::MAX_ITEM_POINTS + 601, "{most}");
    let model = common::fixture_model();
    let px = model.spec.raster.len();
    for x in [3.0, 517.3, 1000.0, 1999.0] {
        let mut views = Vec::new();
        for m in [&long, &short] {
            let mut s = Scene::new(m.clone(), model.clone(), SceneConfig::default());
            let id = s.add_agent(AgentConfig::default(), State { x, y: -1.6, heading: 0.3, speed: 0.0 }, ControlMode::Host).unwrap();
            let mut v = vec![0f32; px];
            s.render_birdview(id, &mut v).unwrap();
            views.push(v);
            assert_eq!(m.is_off_road(&s.agent(id).unwrap().shape(), 0.5), x > 1997.0, "x {x}");
        }
        // The same road: only the lines' joints (butt ends meeting on a
        // straight segment) may differ by a little anti-aliasing.
        let worst = views[0].iter().zip(&views[1]).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        let drivable_same = views[0][..4096].iter().zip(&views[1][..4096]).all(|(a, b)| (a - b).abs() < 2.0 / 255.0);
        assert!(drivable_same && worst < 0.3, "x {x}: worst {worst}");
    }
}
