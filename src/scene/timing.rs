//! How long a step's parts take: wall-clock time and the stepping thread's
//! CPU time. Wall time alone misleads on a loaded machine (a step that
//! waited for a core looks slow); CPU time alone hides waiting. CPU time is
//! the calling thread's (CLOCK_THREAD_CPUTIME_ID): work that ONNX Runtime
//! hands to its own pool threads (intra_op_threads > 1) is not in it.

use std::time::Instant;

/// Seconds each part of one step took: wall clock, and CPU time of the
/// thread that stepped.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepTimings {
    /// Rendering the birdviews (wall).
    pub render: f64,
    /// The model call (wall).
    pub model: f64,
    /// Kinematics, conditions and infraction checks (wall).
    pub kinematics_and_checks: f64,
    /// Rendering, the thread's CPU time.
    pub render_cpu: f64,
    /// The model call, the thread's CPU time.
    pub model_cpu: f64,
    /// Kinematics, conditions and checks, the thread's CPU time.
    pub kinematics_and_checks_cpu: f64,
    /// Model-driven agents in the step's batch.
    pub model_agents: usize,
}

impl StepTimings {
    /// The whole step, wall clock (the parts' sum).
    pub fn total(&self) -> f64 {
        self.render + self.model + self.kinematics_and_checks
    }
    /// The whole step, the thread's CPU time.
    pub fn total_cpu(&self) -> f64 {
        self.render_cpu + self.model_cpu + self.kinematics_and_checks_cpu
    }
}

/// The calling thread's CPU time so far, seconds (0 where the clock is
/// missing: every Linux has it).
pub fn thread_cpu_seconds() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime only writes the timespec it is given.
    let ok = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) } == 0;
    if ok {
        ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
    } else {
        0.0
    }
}

/// Both clocks started together.
pub(crate) struct Stopwatch {
    wall: Instant,
    cpu: f64,
}

impl Stopwatch {
    pub(crate) fn start() -> Stopwatch {
        Stopwatch { wall: Instant::now(), cpu: thread_cpu_seconds() }
    }
    /// (wall, cpu) seconds since start.
    pub(crate) fn elapsed(&self) -> (f64, f64) {
        (self.wall.elapsed().as_secs_f64(), (thread_cpu_seconds() - self.cpu).max(0.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Busy work shows as CPU time close to its wall time; sleeping as wall
    /// time with almost no CPU time.
    #[test]
    fn cpu_time_counts_work_not_waiting() {
        let w = Stopwatch::start();
        std::thread::sleep(std::time::Duration::from_millis(50));
        let (wall, cpu) = w.elapsed();
        assert!(wall >= 0.05 && cpu < 0.02, "sleep: wall {wall} cpu {cpu}");
        let w = Stopwatch::start();
        let mut x = 0u64;
        while w.wall.elapsed().as_secs_f64() < 0.05 {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(std::hint::black_box(1));
        }
        std::hint::black_box(x);
        let (wall, cpu) = w.elapsed();
        // The thread may be preempted on a busy machine: CPU time is at most wall time, and some of it.
        assert!(cpu > 0.0 && cpu <= wall + 0.005, "work: wall {wall} cpu {cpu}");
    }
}
