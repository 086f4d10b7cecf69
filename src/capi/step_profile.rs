//! The last step's timings, wall clock and thread CPU time, in a struct
//! with a leading size (citra_step_timings, the step's own out-param, has
//! the wall times only and a fixed layout).

use super::ffi::boundary;
use super::scene::{citra_scene, scene};
use super::sized::write_sized;
use super::status::citra_status;

/// Seconds the last successful step spent in each part, wall clock and
/// CPU time of the thread that stepped (CLOCK_THREAD_CPUTIME_ID). CPU time
/// well below wall time means the thread waited (for a core, on a busy
/// machine). ONNX Runtime's own pool threads (intra_op_threads > 1) are
/// not in the CPU times. This struct may grow in later versions: set
/// `size = sizeof(citra_step_profile)` before the call.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct citra_step_profile {
    /// Set by the caller to sizeof(citra_step_profile).
    pub size: usize,
    /// The scene's step count after that step (0: no step yet, all times 0).
    pub step: u64,
    /// Model-driven agents in the step's batch.
    pub model_agents: usize,
    /// Rendering the birdviews, wall clock.
    pub render: f64,
    /// The model call, wall clock.
    pub model: f64,
    /// Kinematics, conditions and infraction checks, wall clock.
    pub kinematics_and_checks: f64,
    /// The three parts, wall clock.
    pub total: f64,
    /// Rendering, the thread's CPU time.
    pub render_cpu: f64,
    /// The model call, the thread's CPU time.
    pub model_cpu: f64,
    /// Kinematics, conditions and checks, the thread's CPU time.
    pub kinematics_and_checks_cpu: f64,
    /// The three parts, the thread's CPU time.
    pub total_cpu: f64,
}

/// Fills `*out` with the timings of the scene's last successful
/// citra_scene_step (a failed step leaves them as they were). Set
/// `out->size = sizeof *out` first; an older, shorter struct gets the
/// fields it has.
///
/// # Safety
/// `scene` is live; `out` points to a citra_step_profile whose `size` is set.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_last_step_profile(scene_ptr: *const citra_scene, out: *mut citra_step_profile) -> citra_status {
    boundary(|| {
        let s = scene(scene_ptr)?;
        let t = s.last_step_timings();
        // A failed step changes neither the count nor the timings.
        let step = s.steps();
        let p = citra_step_profile {
            size: 0,
            step,
            model_agents: t.model_agents,
            render: t.render,
            model: t.model,
            kinematics_and_checks: t.kinematics_and_checks,
            total: t.total(),
            render_cpu: t.render_cpu,
            model_cpu: t.model_cpu,
            kinematics_and_checks_cpu: t.kinematics_and_checks_cpu,
            total_cpu: t.total_cpu(),
        };
        write_sized(out, p, std::mem::size_of::<citra_step_profile>(), "out")
    })
}
