//! A scene: agents on a map, their controls, the traffic lights, and the
//! step (the model's dt, 0.1 s by default) that renders, runs the model,
//! moves agents and checks them.

pub mod agent;
pub mod events;
mod host_action;
pub mod infractions;
pub mod neighbours;
pub mod noise;
pub mod timing;

use std::collections::BTreeMap;
use std::sync::Arc;

use crate::error::{check_finite, Error, ErrorKind, Result};
use crate::geometry::{OrientedBox, Vec2};
use crate::kinematics::{self, Action, State};
use crate::map::{LightState, Map};
use crate::model::spec::StepRules;
use crate::model::{Model, StepInputs};
use crate::render::topdown::{render_topdown, AgentStyle, TopdownAgent, TopdownView};
use crate::render::tiles::TileCache;
use crate::render::birdview::MAX_DRAWN_AGENTS;
use crate::render::{render_birdview, BirdviewInput, RasterSpec};
pub use agent::{Agent, AgentConfig, ControlMode, InfractionTotals, Infractions};
pub use events::{Event, EventKind, EventKinds};

/// A target speed counts as reached within this many m/s (the default; a
/// model's metadata may set its own, see [`StepRules`]).
pub use crate::model::spec::TARGET_SPEED_TOLERANCE;
/// The most waypoints one agent may hold.
pub const MAX_WAYPOINTS: usize = 100_000;
/// The most agents one scene may hold.
pub const MAX_AGENTS: usize = 100_000;
/// Coordinates farther than this from the origin are refused (metres).
pub const MAX_COORDINATE: f64 = 1.0e7;
/// The step renders and runs the model for at most this many agents at a
/// time, so that memory stays bounded at any agent count (a birdview is
/// 147 KiB: 1024 of them are 151 MiB, 100,000 would be 14 GiB).
pub const MODEL_CHUNK: usize = 1024;

/// Scene-wide settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SceneConfig {
    /// Seeds the latent noise; the same seed repeats a run bit for bit.
    pub seed: u64,
}

/// Agents on a map, stepped by a model.
pub struct Scene {
    map: Arc<Map>,
    /// The map's rendered tiles, shared with every other scene on the map.
    tiles: Arc<TileCache>,
    model: Option<Arc<Model>>,
    raster: RasterSpec,
    /// dt, waypoint radius, target-speed tolerance: the model's, or the defaults.
    rules: StepRules,
    config: SceneConfig,
    agents: BTreeMap<u64, Agent>,
    next_id: u64,
    steps: u64,
    lights: Vec<LightState>,
    run_programs: bool,
    /// Reused per-step buffers for the large arrays (birdviews, model inputs).
    scratch: Scratch,
    /// The last successful step's timings (for hosts that read them later).
    last_timings: StepTimings,
    /// What happened at the last successful step, in [`Event::order_key`] order.
    events: Vec<Event>,
    /// The kinds of events the step records.
    record_events: EventKinds,
    /// The latent noise's scale (1: the model's prior, as trained).
    latent_scale: f32,
}

/// The largest latent scale a scene takes (beyond it the model sees noise
/// far outside anything it was trained on).
pub const MAX_LATENT_SCALE: f64 = 4.0;

#[derive(Default)]
struct Scratch {
    birdview: Vec<f32>,
    recurrent: Vec<f32>,
    noise: Vec<f32>,
    speed: Vec<f32>,
    target: Vec<f32>,
    mask: Vec<f32>,
    others: Vec<OrientedBox>,
    /// Every agent's box, in id order, and the grid over their centres:
    /// made once per step (or batch of birdviews) for the neighbour lookups.
    near: Near,
    /// The model's outputs of all chunks, applied once every chunk ran.
    actions: Vec<f32>,
    next_recurrent: Vec<f32>,
}

/// Agents' boxes by index (id order) and a grid over their centres.
#[derive(Default)]
struct Near {
    ids: Vec<u64>,
    shapes: Vec<OrientedBox>,
    centres: Vec<Vec2>,
    grid: neighbours::AgentGrid,
    /// The longest box: the view's reach grows by it.
    max_length: f64,
}

pub use timing::StepTimings;
use timing::Stopwatch;

impl Scene {
    /// A scene stepped by `model`. Its birdviews follow the model's raster
    /// spec; it steps by the model's dt and applies its waypoint radius and
    /// target-speed tolerance.
    pub fn new(map: Arc<Map>, model: Arc<Model>, config: SceneConfig) -> Scene {
        let (raster, rules) = (model.spec.raster.clone(), model.spec.rules);
        Self::build(map, Some(model), raster, rules, config)
    }

    /// A scene without a model: it renders birdviews of `raster` (for the
    /// training pipeline) but refuses to step model-driven agents. It applies
    /// the contract's default dt, waypoint radius and tolerance.
    pub fn without_model(map: Arc<Map>, raster: RasterSpec, config: SceneConfig) -> Scene {
        Self::build(map, None, raster, StepRules::DEFAULT, config)
    }

    fn build(map: Arc<Map>, model: Option<Arc<Model>>, raster: RasterSpec, rules: StepRules, config: SceneConfig) -> Scene {
        let lights = vec![LightState::Off; map.light_ids.len()];
        let tiles = TileCache::for_map(&map);
        Scene { map, tiles, model, raster, rules, config, agents: BTreeMap::new(), next_id: 1, steps: 0, lights, run_programs: false, scratch: Scratch::default(), last_timings: StepTimings::default(), events: Vec::new(), record_events: EventKinds::ALL, latent_scale: 1.0 }
    }

    pub fn map(&self) -> &Arc<Map> {
        &self.map
    }
    pub fn model(&self) -> Option<&Arc<Model>> {
        self.model.as_ref()
    }
    pub fn raster(&self) -> &RasterSpec {
        &self.raster
    }
    /// The step length and condition rules this scene applies.
    pub fn rules(&self) -> StepRules {
        self.rules
    }
    /// Map tiles rendered so far (shared by every scene on this map).
    pub fn tiles_cached(&self) -> usize {
        self.tiles.len()
    }
    /// Scales the latent noise every model-driven agent draws (z = scale x
    /// N(0, I)): 1 (the default) samples the model's prior as it was trained;
    /// 0 takes the prior's mean, so agents act on what they see alone
    /// (deterministic given the states: same seed or not); between, less
    /// varied behaviour. Takes [0, MAX_LATENT_SCALE]; anything else (NaN
    /// included) is refused and changes nothing.
    pub fn set_latent_scale(&mut self, scale: f64) -> Result<()> {
        if !(0.0..=MAX_LATENT_SCALE).contains(&scale) {
            return Err(Error::invalid(format!("latent scale {scale} is outside [0, {MAX_LATENT_SCALE}]")));
        }
        self.latent_scale = scale as f32;
        Ok(())
    }
    /// The latent noise's scale (see [`Scene::set_latent_scale`]).
    pub fn latent_scale(&self) -> f64 {
        self.latent_scale as f64
    }
    /// Steps taken so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }
    /// Scene time in seconds (steps times dt).
    pub fn time(&self) -> f64 {
        self.steps as f64 * self.rules.dt
    }
    pub fn agent(&self, id: u64) -> Result<&Agent> {
        self.agents.get(&id).ok_or_else(|| Error::not_found(format!("no agent with id {id}")))
    }
    fn agent_mut(&mut self, id: u64) -> Result<&mut Agent> {
        self.agents.get_mut(&id).ok_or_else(|| Error::not_found(format!("no agent with id {id}")))
    }
    /// All agents in ascending id order.
    pub fn agents(&self) -> impl Iterator<Item = &Agent> {
        self.agents.values()
    }
    pub fn agent_count(&self) -> usize {
        self.agents.len()
    }
    fn recurrent_size(&self) -> usize {
        self.model.as_ref().map_or(0, |m| m.spec.recurrent_size)
    }

    /// Adds an agent; returns its id (ids are never reused within a scene).
    pub fn add_agent(&mut self, config: AgentConfig, state: State, mode: ControlMode) -> Result<u64> {
        check_config(&config)?;
        check_state(&state)?;
        if self.agents.len() >= MAX_AGENTS {
            return Err(Error::invalid(format!("a scene holds at most {MAX_AGENTS} agents")));
        }
        let id = self.next_id;
        self.next_id += 1;
        let agent = Agent {
            id,
            config,
            state,
            mode,
            waypoints: Vec::new(),
            waypoint_index: 0,
            target_speed: None,
            target_speed_reached: false,
            target_speed_ever_reached: false,
            host_action: Action::default(),
            recurrent: vec![0.0; self.recurrent_size()],
            infractions: Infractions::default(),
            totals: InfractionTotals::default(),
            on_stop_lines: Vec::new(),
            overlapping: Vec::new(),
        };
        self.agents.insert(id, agent);
        Ok(id)
    }

    pub fn remove_agent(&mut self, id: u64) -> Result<()> {
        self.agents.remove(&id).map(|_| ()).ok_or_else(|| Error::not_found(format!("no agent with id {id}")))
    }

    /// Sets an agent's state (host-driven agents each step; model-driven
    /// agents are teleported).
    pub fn set_state(&mut self, id: u64, state: State) -> Result<()> {
        check_state(&state)?;
        self.agent_mut(id)?.state = state;
        Ok(())
    }

    /// Sets many agents' states; checks them all first, so an error changes nothing.
    pub fn set_states(&mut self, ids: &[u64], states: &[State]) -> Result<()> {
        if ids.len() != states.len() {
            return Err(Error::invalid(format!("{} ids but {} states", ids.len(), states.len())));
        }
        for (id, st) in ids.iter().zip(states) {
            check_state(st).map_err(|e| Error::invalid(format!("agent {id}: {}", e.message)))?;
            self.agent(*id)?;
        }
        for (id, st) in ids.iter().zip(states) {
            self.agent_mut(*id)?.state = *st;
        }
        Ok(())
    }

    /// Switches who drives an agent; one entering [`ControlMode::HostAction`]
    /// starts with the zero action.
    pub fn set_mode(&mut self, id: u64, mode: ControlMode) -> Result<()> {
        let a = self.agent_mut(id)?;
        if mode == ControlMode::HostAction && a.mode != mode {
            a.host_action = Action::default();
        }
        a.mode = mode;
        Ok(())
    }

    /// Replaces the agent's waypoints (empty clears them); the first becomes current.
    pub fn set_waypoints(&mut self, id: u64, points: &[Vec2]) -> Result<()> {
        if points.len() > MAX_WAYPOINTS {
            return Err(Error::invalid(format!("{} waypoints given, at most {MAX_WAYPOINTS} allowed", points.len())));
        }
        for (k, p) in points.iter().enumerate() {
            check_coordinate(&format!("waypoint {k} x"), p.x)?;
            check_coordinate(&format!("waypoint {k} y"), p.y)?;
        }
        let a = self.agent_mut(id)?;
        a.waypoints = points.to_vec();
        a.waypoint_index = 0;
        Ok(())
    }

    /// Sets (Some) or clears (None) the agent's target speed, m/s.
    pub fn set_target_speed(&mut self, id: u64, target: Option<f64>) -> Result<()> {
        if let Some(v) = target {
            check_finite("target speed", v)?;
            if !(0.0..=200.0).contains(&v) {
                return Err(Error::invalid(format!("target speed {v} m/s is outside [0, 200]")));
            }
        }
        let a = self.agent_mut(id)?;
        a.target_speed = target;
        a.target_speed_reached = false;
        a.target_speed_ever_reached = false;
        Ok(())
    }

    /// Sets one light's state; stops the map's programs from overriding it.
    pub fn set_light(&mut self, light_id: &str, state: LightState) -> Result<()> {
        let idx = self.map.light_index(light_id).ok_or_else(|| Error::not_found(format!("the map has no traffic light '{light_id}'")))?;
        self.lights[idx] = state;
        self.run_programs = false;
        Ok(())
    }

    /// Sets every light (in map order); stops the programs.
    pub fn set_lights(&mut self, states: &[LightState]) -> Result<()> {
        if states.len() != self.lights.len() {
            return Err(Error::invalid(format!("{} light states given, the map has {} lights", states.len(), self.lights.len())));
        }
        self.lights.copy_from_slice(states);
        self.run_programs = false;
        Ok(())
    }

    /// Lets the map's light programs drive every light from now on (true), or
    /// hands the lights back to the host (false).
    pub fn run_light_programs(&mut self, on: bool) -> Result<()> {
        if on && self.map.programs.is_empty() {
            return Err(Error::invalid(format!("{} has no traffic-light programs", self.map.source)));
        }
        self.run_programs = on;
        if on {
            self.apply_programs();
        }
        Ok(())
    }

    pub fn light_states(&self) -> &[LightState] {
        &self.lights
    }

    fn apply_programs(&mut self) {
        // The map's own evaluation, so citra_map_light_states_at shows what a scene does.
        self.map.apply_light_programs(self.time(), &mut self.lights);
    }

    pub fn recurrent_state(&self, id: u64) -> Result<&[f32]> {
        Ok(&self.agent(id)?.recurrent)
    }

    /// Imports a recurrent state (from a checkpoint); must be the model's size.
    pub fn set_recurrent_state(&mut self, id: u64, h: &[f32]) -> Result<()> {
        let r = self.recurrent_size();
        if h.len() != r {
            return Err(Error::invalid(format!("recurrent state has {} floats, the model's has {r}", h.len())));
        }
        if let Some(i) = h.iter().position(|v| !v.is_finite()) {
            return Err(Error::invalid(format!("recurrent state value {i} is not finite")));
        }
        self.agent_mut(id)?.recurrent.copy_from_slice(h);
        Ok(())
    }

    /// Renders agent `id`'s birdview into `out` (`raster().len()` floats).
    pub fn render_birdview(&mut self, id: u64, out: &mut [f32]) -> Result<()> {
        if out.len() < self.raster.len() {
            return Err(Error::new(ErrorKind::BufferTooSmall, format!("birdview buffer holds {} floats, the raster needs {}", out.len(), self.raster.len())));
        }
        if out.len() != self.raster.len() {
            return Err(Error::invalid(format!("birdview buffer holds {} floats, the raster needs exactly {}", out.len(), self.raster.len())));
        }
        self.agent(id)?;
        let mut others = std::mem::take(&mut self.scratch.others);
        self.gather_others(id, &mut others);
        self.render_one(id, &others, out);
        self.scratch.others = others;
        Ok(())
    }

    /// Renders the birdviews of `ids` one after the other into `out`
    /// (`ids.len()` x `raster().len()` floats, exactly). The same pictures as
    /// [`Scene::render_birdview`] for each, with one neighbour grid for all.
    /// On error `out` is unchanged.
    pub fn render_birdviews(&mut self, ids: &[u64], out: &mut [f32]) -> Result<()> {
        let per = self.raster.len();
        let need = ids.len().checked_mul(per).ok_or_else(|| Error::invalid(format!("{} birdviews overflow the address space", ids.len())))?;
        if out.len() < need {
            return Err(Error::new(ErrorKind::BufferTooSmall, format!("birdview buffer holds {} floats, {} birdviews need {need}", out.len(), ids.len())));
        }
        if out.len() != need {
            return Err(Error::invalid(format!("birdview buffer holds {} floats, {} birdviews need exactly {need}", out.len(), ids.len())));
        }
        for id in ids {
            self.agent(*id)?;
        }
        let mut s = std::mem::take(&mut self.scratch);
        self.index_neighbours(&mut s.near);
        for (k, id) in ids.iter().enumerate() {
            self.gather_near(&s.near, *id, &mut s.others);
            self.render_one(*id, &s.others, &mut out[k * per..(k + 1) * per]);
        }
        self.scratch = s;
        Ok(())
    }

    fn render_one(&self, id: u64, others: &[OrientedBox], out: &mut [f32]) {
        let a = &self.agents[&id];
        let input = BirdviewInput {
            map: &self.map,
            tiles: &self.tiles,
            ego: a.shape(),
            others,
            waypoint: a.current_waypoint(),
            waypoint_radius: self.rules.waypoint_radius,
            light_states: &self.lights,
        };
        render_birdview(&self.raster, &input, out);
    }

    /// The boxes of every agent but `ego` that may appear in its view (one
    /// view: a scan; many views use [`Scene::gather_near`]).
    fn gather_others(&self, ego: u64, out: &mut Vec<OrientedBox>) {
        out.clear();
        let Some(e) = self.agents.get(&ego) else { return };
        let reach = self.raster.view_radius();
        for a in self.agents.values() {
            if a.id == ego {
                continue;
            }
            let (dx, dy) = (a.state.x - e.state.x, a.state.y - e.state.y);
            let r = reach + a.config.length;
            if dx * dx + dy * dy <= r * r {
                out.push(a.shape());
            }
        }
    }

    /// Indexes every agent's box for [`Scene::gather_near`]: cells of half a
    /// view's reach, so a view looks at some 5 x 5 cells.
    fn index_neighbours(&self, near: &mut Near) {
        near.ids.clear();
        near.shapes.clear();
        near.centres.clear();
        near.max_length = 0.0;
        for a in self.agents.values() {
            near.ids.push(a.id);
            near.shapes.push(a.shape());
            near.centres.push(Vec2::new(a.state.x, a.state.y));
            near.max_length = near.max_length.max(a.config.length);
        }
        near.grid.rebuild(&near.centres, self.raster.view_radius() * 0.5);
    }

    /// [`Scene::gather_others`] through the grid: the same boxes (in another
    /// order, which the renderer's max-combination does not see).
    ///
    /// A crowded view (at least MAX_DRAWN_AGENTS boxes centred within
    /// [`RasterSpec::sure_radius`], all of them surely in the image) gets
    /// only those: they are nearer than any box outside, so the renderer
    /// draws the same nearest MAX_DRAWN_AGENTS of them as of everything in
    /// reach (ties are broken by the boxes themselves, not their order),
    /// without testing the thousands of boxes a crowd puts in reach.
    fn gather_near(&self, near: &Near, ego: u64, out: &mut Vec<OrientedBox>) {
        out.clear();
        let Some(e) = self.agents.get(&ego) else { return };
        let c = Vec2::new(e.state.x, e.state.y);
        if near.ids.len() > MAX_DRAWN_AGENTS + 1 {
            let sure = self.raster.sure_radius();
            near.grid.for_each_in(&crate::geometry::Aabb { min: c, max: c }.expanded(sure), |i| {
                let d = near.centres[i] - c;
                if near.ids[i] != ego && d.x * d.x + d.y * d.y <= sure * sure {
                    out.push(near.shapes[i]);
                }
            });
            if out.len() >= MAX_DRAWN_AGENTS {
                return;
            }
            out.clear();
        }
        let reach = self.raster.view_radius();
        let area = crate::geometry::Aabb { min: c, max: c }.expanded(reach + near.max_length);
        near.grid.for_each_in(&area, |i| {
            if near.ids[i] == ego {
                return;
            }
            let d = near.centres[i] - c;
            let r = reach + near.shapes[i].length;
            if d.x * d.x + d.y * d.y <= r * r {
                out.push(near.shapes[i]);
            }
        });
    }

    /// Advances the scene by one step of `rules().dt` seconds. On error nothing changes.
    pub fn step(&mut self) -> Result<StepTimings> {
        let mut timings = StepTimings::default();
        let saved_lights = self.lights.clone();
        if self.run_programs {
            self.apply_programs();
        }
        let driven: Vec<u64> = self.agents.values().filter(|a| a.mode == ControlMode::Model).map(|a| a.id).collect();
        if !driven.is_empty() {
            let result = self.drive(&driven, &mut timings);
            if let Err(e) = result {
                self.lights = saved_lights;
                return Err(e);
            }
        }
        let t0 = Stopwatch::start();
        self.move_host_action_agents();
        self.steps += 1;
        let step = self.steps;
        let map = self.map.clone();
        let lights = self.lights.clone();
        let rules = self.rules;
        let mut events = std::mem::take(&mut self.events);
        events.clear();
        for a in self.agents.values_mut() {
            advance_conditions(a, &rules, step, &mut events);
        }
        let mut all: Vec<&mut Agent> = self.agents.values_mut().collect();
        infractions::check_all(&map, &lights, &mut all, step, &mut events);
        let record = self.record_events;
        events.retain(|e| record.contains(&e.kind));
        events.sort_unstable_by_key(Event::order_key);
        self.events = events;
        let (wall, cpu) = t0.elapsed();
        timings.kinematics_and_checks += wall;
        timings.kinematics_and_checks_cpu += cpu;
        self.last_timings = timings;
        Ok(timings)
    }

    /// The timings of the last successful step (zeros before the first).
    pub fn last_step_timings(&self) -> StepTimings {
        self.last_timings
    }

    /// What happened at the last successful step (none before the first):
    /// by agent id, then kind, then the other agent, light or waypoint.
    /// Agents removed since keep their events here until the next step.
    pub fn events(&self) -> &[Event] {
        &self.events
    }

    /// Which kinds of events the step records from now on (all, by default).
    pub fn set_event_kinds(&mut self, kinds: EventKinds) {
        self.record_events = kinds;
    }

    pub fn event_kinds(&self) -> EventKinds {
        self.record_events
    }

    /// Renders, runs the model and moves the model-driven agents. Every
    /// birdview shows the states before the step; agents are rendered and
    /// run through the model [`MODEL_CHUNK`] at a time (bounded memory), and
    /// moved once every chunk has run (on error nothing moves).
    fn drive(&mut self, driven: &[u64], timings: &mut StepTimings) -> Result<()> {
        let model = self.model.clone().ok_or_else(|| {
            Error::new(ErrorKind::NoModel, "the scene has no model, so it cannot step model-driven agents (make them host-driven or give the scene a model)")
        })?;
        let spec = &model.spec;
        let n = driven.len();
        let (px, r, z) = (self.raster.len(), spec.recurrent_size, spec.latent_size);
        timings.model_agents = n;
        let mut s = std::mem::take(&mut self.scratch);
        let t0 = Stopwatch::start();
        self.index_neighbours(&mut s.near);
        (timings.render, timings.render_cpu) = t0.elapsed();
        s.actions.clear();
        s.next_recurrent.clear();
        let mut result = Ok(());
        for chunk in driven.chunks(MODEL_CHUNK) {
            let m = chunk.len();
            let t0 = Stopwatch::start();
            s.birdview.resize(m * px, 0.0);
            s.recurrent.resize(m * r, 0.0);
            s.noise.resize(m * z, 0.0);
            s.speed.resize(m, 0.0);
            s.target.resize(m, 0.0);
            s.mask.resize(m, 0.0);
            for (k, id) in chunk.iter().enumerate() {
                self.gather_near(&s.near, *id, &mut s.others);
                self.render_one(*id, &s.others, &mut s.birdview[k * px..(k + 1) * px]);
                let a = &self.agents[id];
                s.recurrent[k * r..(k + 1) * r].copy_from_slice(&a.recurrent);
                let zk = &mut s.noise[k * z..(k + 1) * z];
                noise::latent_noise(self.config.seed, *id, self.steps, zk);
                if self.latent_scale != 1.0 {
                    zk.iter_mut().for_each(|v| *v *= self.latent_scale);
                }
                s.speed[k] = a.state.speed as f32;
                s.target[k] = a.target_speed.unwrap_or(0.0) as f32;
                s.mask[k] = a.target_speed.is_some() as u8 as f32;
            }
            let (w, c) = t0.elapsed();
            timings.render += w;
            timings.render_cpu += c;
            let t1 = Stopwatch::start();
            let out = model.run(&StepInputs {
                n: m,
                birdview: &s.birdview,
                recurrent_state: &s.recurrent,
                latent_noise: &s.noise,
                speed: &s.speed,
                target_speed: &s.target,
                target_speed_mask: &s.mask,
            });
            let (w, c) = t1.elapsed();
            timings.model += w;
            timings.model_cpu += c;
            match out {
                Ok(o) => {
                    s.actions.extend_from_slice(&o.action);
                    s.next_recurrent.extend_from_slice(&o.next_recurrent_state);
                }
                Err(e) => {
                    result = Err(e);
                    break;
                }
            }
        }
        if let Err(e) = result {
            self.scratch = s;
            return Err(e);
        }
        let t2 = Stopwatch::start();
        let limits = spec.limits;
        for (k, id) in driven.iter().enumerate() {
            let a = self.agents.get_mut(id).expect("driven ids come from the map");
            let action = limits.clamp(Action { acceleration: s.actions[2 * k] as f64, steering: s.actions[2 * k + 1] as f64 });
            a.state = kinematics::step(a.state, action, a.config.rear_axle_offset, self.rules.dt, limits.max_speed);
            a.recurrent.copy_from_slice(&s.next_recurrent[k * r..(k + 1) * r]);
        }
        self.scratch = s;
        (timings.kinematics_and_checks, timings.kinematics_and_checks_cpu) = t2.elapsed();
        Ok(())
    }

    /// A colour top-down picture of the scene.
    pub fn render_topdown(&self, view: &TopdownView) -> Result<tiny_skia::Pixmap> {
        let agents: Vec<TopdownAgent> = self
            .agents
            .values()
            .map(|a| TopdownAgent {
                shape: a.shape(),
                style: if a.infractions.collision || a.infractions.off_road || a.infractions.red_light {
                    AgentStyle::Infraction
                } else if a.mode == ControlMode::Model {
                    AgentStyle::Model
                } else {
                    AgentStyle::Host
                },
                waypoints: &a.waypoints[a.waypoint_index.min(a.waypoints.len())..],
            })
            .collect();
        render_topdown(&self.map, &self.lights, &agents, view)
    }
}

/// Moves on to the next waypoint(s) when reached and updates the
/// target-speed flags; appends an event for each waypoint passed and for a
/// target speed reached that was not at the last step.
fn advance_conditions(a: &mut Agent, rules: &StepRules, step: u64, events: &mut Vec<Event>) {
    let pos = Vec2::new(a.state.x, a.state.y);
    while let Some(w) = a.current_waypoint() {
        if (w - pos).norm() <= rules.waypoint_radius {
            events.push(Event { step, agent: a.id, kind: EventKind::WaypointReached { index: a.waypoint_index } });
            a.waypoint_index += 1;
        } else {
            break;
        }
    }
    if let Some(t) = a.target_speed {
        let reached = (a.state.speed - t).abs() <= rules.target_speed_tolerance;
        if reached && !a.target_speed_reached {
            events.push(Event { step, agent: a.id, kind: EventKind::TargetSpeedReached });
        }
        a.target_speed_reached = reached;
        a.target_speed_ever_reached |= reached;
    }
}

fn check_coordinate(name: &str, v: f64) -> Result<()> {
    check_finite(name, v)?;
    if v.abs() > MAX_COORDINATE {
        return Err(Error::invalid(format!("{name} = {v} is farther than {MAX_COORDINATE} m from the origin")));
    }
    Ok(())
}

fn check_state(s: &State) -> Result<()> {
    check_coordinate("x", s.x)?;
    check_coordinate("y", s.y)?;
    check_finite("heading", s.heading)?;
    check_finite("speed", s.speed)?;
    if s.speed < 0.0 || s.speed > 200.0 {
        return Err(Error::invalid(format!("speed {} m/s is outside [0, 200] (agents do not reverse)", s.speed)));
    }
    Ok(())
}

fn check_config(c: &AgentConfig) -> Result<()> {
    for (name, v, hi) in [("length", c.length, 50.0), ("width", c.width, 10.0), ("rear_axle_offset", c.rear_axle_offset, 25.0)] {
        check_finite(name, v)?;
        if !(v > 0.0 && v <= hi) {
            return Err(Error::invalid(format!("agent {name} {v} m is outside (0, {hi}]")));
        }
    }
    Ok(())
}
