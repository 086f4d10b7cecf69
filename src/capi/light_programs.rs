//! Light programs for any map: loading a program file (ours or
//! torchdrivesim's CARLA controller) onto a loaded map, which gives a new
//! map (maps are immutable), and reading what the programs show.

use std::ffi::c_char;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::ffi::{boundary, finite, handle, into_handle, non_null, slice, slice_mut, string, write_out, CResult};
use super::map::citra_map;
use super::sized::{read_sized, write_sized};
use super::status::{citra_status, CError};
use crate::map::light_programs::{self, ProgramFormat, ProgramOptions};
use crate::map::LightState;

/// Kinds of light-program files (values of citra_light_program_options.format).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum citra_light_program_format {
    /// Our JSON light-program file (docs/map-json.md, "Light-program files").
    Citra = 0,
    /// torchdrivesim's `carla_TownXX_traffic_light_controller.json`, matched
    /// to the map's lights through its `carla_TownXX_stoplines.json`.
    Torchdrivesim = 1,
}

c_enum!(citra_light_program_format <=> ProgramFormat { Citra => "citra", Torchdrivesim => "torchdrivesim" });

/// How citra_map_load_light_programs reads a file. This struct may grow in
/// later versions: set `size = sizeof(citra_light_program_options)`, fill
/// it with citra_light_program_options_default, then change what you need.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct citra_light_program_options {
    /// Set by the caller to sizeof(citra_light_program_options).
    pub size: usize,
    /// A citra_light_program_format (default CITRA_LIGHT_PROGRAM_FORMAT_CITRA).
    pub format: u32,
    /// torchdrivesim: the stop-line file (NUL-terminated, borrowed for the
    /// call); NULL (the default): the controller's sibling,
    /// `X_traffic_light_controller.json` -> `X_stoplines.json`.
    pub stop_lines_path: *const c_char,
    /// torchdrivesim: the map was loaded with citra_map_options.left_handed
    /// (CARLA's towns are): mirror the file's y the same way (default false).
    pub left_handed: bool,
    /// torchdrivesim: a map light plays the controller light whose stop
    /// line is nearest its own stop lines' mean middle point, if within
    /// this many metres (default 3); farther, it is in no program.
    pub match_radius: f64,
    /// NULL (the default) or `offset_count` seconds, one per program in
    /// file order: the time into each program's cycle at scene time 0
    /// (replacing the file's offsets and random_start).
    pub offsets: *const f64,
    /// Number of offsets (must equal the file's program count when given).
    pub offset_count: usize,
    /// Start each program at the beginning of a phase drawn from `seed`,
    /// as torchdrivesim's state machines do on reset (default false: the
    /// file's offsets; torchdrivesim's machines start at their lowest state).
    pub random_start: bool,
    /// Seeds random_start: the same seed, the same starts.
    pub seed: u64,
}

fn defaults() -> citra_light_program_options {
    let d = ProgramOptions::default();
    citra_light_program_options {
        size: std::mem::size_of::<citra_light_program_options>(),
        format: citra_light_program_format::from(d.format) as u32,
        stop_lines_path: std::ptr::null(),
        left_handed: d.left_handed,
        match_radius: d.match_radius,
        offsets: std::ptr::null(),
        offset_count: 0,
        random_start: d.random_start,
        seed: d.seed,
    }
}

fn options(opts: *const citra_light_program_options) -> CResult<ProgramOptions> {
    let o = if opts.is_null() { defaults() } else { read_sized(opts, defaults(), std::mem::size_of::<citra_light_program_options>(), "opts")? };
    let format = citra_light_program_format::parse(o.format, "format")?.into();
    let stop_lines = if o.stop_lines_path.is_null() { None } else { Some(PathBuf::from(string(o.stop_lines_path, "stop_lines_path")?)) };
    let offsets = if o.offsets.is_null() && o.offset_count == 0 { None } else { Some(slice(o.offsets, o.offset_count, "offsets")?.to_vec()) };
    Ok(ProgramOptions { format, stop_lines, left_handed: o.left_handed, match_radius: finite("match_radius", o.match_radius)?, offsets, random_start: o.random_start, seed: o.seed })
}

/// Fills `*out` with the defaults. Set `out->size = sizeof *out` first.
///
/// # Safety
/// `out` points to a citra_light_program_options whose `size` is set.
#[no_mangle]
pub unsafe extern "C" fn citra_light_program_options_default(out: *mut citra_light_program_options) -> citra_status {
    boundary(|| write_sized(out, defaults(), std::mem::size_of::<citra_light_program_options>(), "out"))
}

/// Loads the light programs of `path` onto `map` and gives a new map, the
/// same in all else, whose programs are the file's (the map's own, such as
/// a SUMO net's, are replaced). `map` is unchanged (maps are immutable) and
/// may be freed at once. Then citra_scene_run_light_programs on a scene of
/// the new map runs them, on a Lanelet2, JSON or geometry map as on a SUMO
/// net. `opts` NULL: the defaults (our JSON format). Files may be gzipped.
///
/// Lights that no program controls show CITRA_LIGHT_STATE_OFF (not drawn,
/// never run) unless the host sets them; so does every light of a map
/// without programs (Lanelet2, geometry) until the host sets it.
///
/// Errors, `*out` unchanged: CITRA_STATUS_IO (a file missing or unreadable),
/// CITRA_STATUS_MAP_FORMAT (a malformed file, a program naming a light the
/// map lacks, a phase of zero duration; the message names the file and the
/// fault), CITRA_STATUS_INVALID_ARGUMENT (bad options, an offset count that
/// is not the program count, a torchdrivesim controller whose stop-line
/// file cannot be found by name). The caller owns `*out` (citra_map_free).
///
/// # Safety
/// `map` is live; `path` is NUL-terminated; `opts` is NULL or a readable
/// citra_light_program_options with `size` set (its pointers valid for the
/// call); `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn citra_map_load_light_programs(map: *const citra_map, path: *const c_char, opts: *const citra_light_program_options, out: *mut *mut citra_map) -> citra_status {
    boundary(|| {
        let m = handle(map, "map")?;
        let p = string(path, "path")?;
        non_null(out, "out")?;
        let o = options(opts)?;
        let programs = light_programs::load_programs(&m.inner, Path::new(p), &o)?;
        let source = format!("{} + {p}", m.inner.source);
        let with = m.inner.with_light_programs(programs, &source)?;
        write_out(out, into_handle(citra_map { inner: Arc::new(with) }), "out")
    })
}

/// The number of light programs of the map (a SUMO net's tlLogics, a
/// loaded program file's programs; 0 for Lanelet2 and geometry maps).
///
/// # Safety
/// `map` is live; `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn citra_map_light_program_count(map: *const citra_map, out: *mut usize) -> citra_status {
    boundary(|| write_out(out, handle(map, "map")?.inner.programs.len(), "out"))
}

/// The program (0-based, in load order) that sets light `light` when the
/// programs run: the last one that lists it. CITRA_STATUS_NOT_FOUND for a
/// light no program controls (it shows what the host sets, OFF until then);
/// CITRA_STATUS_INVALID_ARGUMENT for a light index out of range.
///
/// # Safety
/// `map` is live; `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn citra_map_light_program_of(map: *const citra_map, light: usize, out: *mut usize) -> citra_status {
    boundary(|| {
        let m = &handle(map, "map")?.inner;
        non_null(out, "out")?;
        if light >= m.light_ids.len() {
            return Err(CError::new(citra_status::InvalidArgument, format!("light index {light} >= {}", m.light_ids.len())));
        }
        let p = m.light_program_of(light).ok_or_else(|| CError::new(citra_status::NotFound, format!("light '{}' is in no program", m.light_ids[light])))?;
        write_out(out, p, "out")
    })
}

/// Writes into `states` (`count` = the map's light count) the
/// citra_light_state each light shows at scene time `time` (seconds) when
/// the map's programs run: what a scene with citra_scene_run_light_programs
/// on shows during the step that starts then (step k starts at k x dt).
/// Lights no program controls get CITRA_LIGHT_STATE_OFF. A host can draw
/// or log lights with it without a scene.
///
/// # Safety
/// `map` is live; `states` holds `count` writable values.
#[no_mangle]
pub unsafe extern "C" fn citra_map_light_states_at(map: *const citra_map, time: f64, states: *mut u32, count: usize) -> citra_status {
    boundary(|| {
        let m = &handle(map, "map")?.inner;
        let t = finite("time", time)?;
        let n = m.light_ids.len();
        if count != n {
            let status = if count < n { citra_status::BufferTooSmall } else { citra_status::InvalidArgument };
            return Err(CError::new(status, format!("count is {count}; the map has {n} lights")));
        }
        let dst = slice_mut(states, count, "states")?;
        let mut s = vec![LightState::Off; n];
        m.program_light_states(t, &mut s);
        for (d, v) in dst.iter_mut().zip(s) {
            *d = super::lights::citra_light_state::from(v) as u32;
        }
        Ok(())
    })
}

/// Saves the map's light programs as our light-program file (JSON), for
/// any map: a SUMO net's tlLogics or torchdrivesim's controller become a
/// file that citra_map_load_light_programs loads onto the same map again.
///
/// # Safety
/// `map` is live; `path` is NUL-terminated.
#[no_mangle]
pub unsafe extern "C" fn citra_map_save_light_programs(map: *const citra_map, path: *const c_char) -> citra_status {
    boundary(|| {
        let m = handle(map, "map")?;
        let p = string(path, "path")?;
        std::fs::write(p, light_programs::programs_to_string(&m.inner)).map_err(|e| CError::new(citra_status::Io, format!("{p}: {e}")))
    })
}
