//! Stepping many scenes in one call, across a bounded number of threads: a
//! vector of environments (or any host with many independent scenes) steps
//! them all without a call, and a language runtime's lock, per scene.

use std::collections::HashSet;
use std::sync::{Mutex, MutexGuard};

use super::ffi::{boundary, catch, handle, CResult};
use super::scene::citra_scene;
use super::status::{citra_status, CError};
use crate::scene::Scene;

/// The most threads one call may ask for.
const MAX_THREADS: usize = 1024;

/// Stack of each worker thread (the calling thread's usual 8 MiB; only
/// what is touched is committed).
const WORKER_STACK: usize = 8 << 20;

/// Steps `n` independent scenes once each, as citra_scene_step would one
/// by one, on up to `threads` threads: the calling thread and
/// min(threads, n) - 1 threads started for the call and ended before it
/// returns. `threads` 0: as many as the cores this process may run on
/// (std::thread::available_parallelism); 1: every scene on the calling
/// thread, in order, no thread started; more than 1024 is
/// CITRA_STATUS_INVALID_ARGUMENT. Each scene's result is exactly what
/// citra_scene_step gives it (its seed decides, not the thread or the
/// order): its agents, reports, events (citra_scene_events) and step
/// profile (citra_scene_last_step_profile, the CPU times of the thread that
/// stepped it). Scenes may share maps and models: a model opens one ONNX
/// Runtime session per concurrent call (up to the process's cores), so
/// model calls of scenes on one model run in parallel too.
///
/// `statuses` receives one status per scene: CITRA_STATUS_OK exactly for
/// the scenes that stepped. The call first checks every entry and locks
/// every scene; it is refused, nothing stepped and every `statuses[i]` set
/// to the refusal's status, when an entry is NULL
/// (CITRA_STATUS_NULL_POINTER), not a live scene
/// (CITRA_STATUS_INVALID_HANDLE), the same scene as an earlier entry
/// (CITRA_STATUS_INVALID_ARGUMENT: a scene may appear once per call), or a
/// scene in use by another thread (CITRA_STATUS_BUSY); the message
/// (citra_last_error) names the entry. Otherwise each scene steps on its
/// own: one whose step fails is left exactly as it was and gets its
/// status, the others step. Returns CITRA_STATUS_OK when every scene
/// stepped, else the status of the first failing entry, whose message is
/// the calling thread's last error ("scenes[i]: ..."). `n` 0 does nothing
/// (`scenes` and `statuses` may then be NULL); `statuses` NULL with `n` >
/// 0 is CITRA_STATUS_NULL_POINTER, and so is `scenes` NULL (a refusal).
///
/// # Safety
/// `scenes` points to `n` scene pointers and `statuses` to `n` writable
/// citra_status (or either is NULL with `n` 0); no scene in `scenes` may be
/// freed during the call.
#[no_mangle]
pub unsafe extern "C" fn citra_scene_step_many(scenes: *const *mut citra_scene, n: usize, threads: usize, statuses: *mut citra_status) -> citra_status {
    boundary(|| {
        if n == 0 {
            return Ok(());
        }
        if statuses.is_null() {
            return Err(CError::new(citra_status::NullPointer, "statuses is NULL"));
        }
        if n > isize::MAX as usize / std::mem::size_of::<citra_status>() {
            return Err(CError::new(citra_status::InvalidArgument, format!("n = {n} is too large")));
        }
        // Written through the pointer, never read: the caller's memory need
        // not hold valid statuses before the call.
        let set = |i: usize, s: citra_status| unsafe { statuses.add(i).write(s) };
        let mut guards = match lock_all(scenes, n, threads) {
            Ok(g) => g,
            Err(e) => {
                (0..n).for_each(|i| set(i, e.status));
                return Err(e);
            }
        };
        let work: Vec<&mut Scene> = guards.iter_mut().map(|g| &mut **g).collect();
        let results = run_parallel(work, threads_for(threads, n), |s| s.step().map(|_| ()).map_err(CError::from));
        drop(guards);
        let mut first: Option<(usize, CError)> = None;
        let mut failed = 0;
        for (i, r) in results.into_iter().enumerate() {
            match r {
                Ok(()) => set(i, citra_status::Ok),
                Err(e) => {
                    set(i, e.status);
                    failed += 1;
                    first.get_or_insert((i, e));
                }
            }
        }
        match first {
            None => Ok(()),
            Some((i, e)) => {
                let more = if failed > 1 { format!(" ({} more of the {n} scenes failed: see statuses)", failed - 1) } else { String::new() };
                Err(CError::new(e.status, format!("scenes[{i}]: {}{more}", e.message)))
            }
        }
    })
}

/// Checks the arguments and locks every scene (a refusal unlocks them all
/// again by dropping the guards).
fn lock_all<'a>(scenes: *const *mut citra_scene, n: usize, threads: usize) -> CResult<Vec<MutexGuard<'a, Scene>>> {
    if scenes.is_null() {
        return Err(CError::new(citra_status::NullPointer, "scenes is NULL"));
    }
    if threads > MAX_THREADS {
        return Err(CError::new(citra_status::InvalidArgument, format!("threads = {threads}: at most {MAX_THREADS}")));
    }
    if n > isize::MAX as usize / std::mem::size_of::<*mut citra_scene>() {
        return Err(CError::new(citra_status::InvalidArgument, format!("n = {n} is too large")));
    }
    // SAFETY: non-NULL, and the caller promises n readable pointers.
    let list = unsafe { std::slice::from_raw_parts(scenes, n) };
    let mut seen: HashSet<usize> = HashSet::with_capacity(n);
    let mut handles = Vec::with_capacity(n);
    for (i, &p) in list.iter().enumerate() {
        let h: &citra_scene = handle(p, &format!("scenes[{i}]"))?;
        if !seen.insert(p as usize) {
            let j = list[..i].iter().position(|&q| q == p).unwrap_or(0);
            return Err(CError::new(citra_status::InvalidArgument, format!("scenes[{i}] is scenes[{j}] again: a scene may appear once per call")));
        }
        handles.push(h);
    }
    let mut guards = Vec::with_capacity(n);
    for (i, h) in handles.into_iter().enumerate() {
        match h.lock() {
            Ok(g) => guards.push(g),
            Err(e) => return Err(CError::new(e.status, format!("scenes[{i}]: {} (nothing was stepped)", e.message))),
        }
    }
    Ok(guards)
}

/// The threads a call uses: `threads` (0: the available cores), at most one per scene.
fn threads_for(threads: usize, n: usize) -> usize {
    let t = if threads == 0 { std::thread::available_parallelism().map(|c| c.get()).unwrap_or(1) } else { threads };
    t.clamp(1, n.max(1))
}

/// Runs `f` on every item, on the calling thread and up to `threads - 1`
/// scoped threads that take the next item as they finish one (a thread
/// that cannot be started leaves its share to the others). A panic in `f`
/// is that item's CITRA_STATUS_PANIC. Results in the items' order.
fn run_parallel<T: Send>(items: Vec<T>, threads: usize, f: impl Fn(T) -> CResult<()> + Sync) -> Vec<CResult<()>> {
    let n = items.len();
    if threads <= 1 || n <= 1 {
        return items.into_iter().map(|it| catch(|| f(it))).collect();
    }
    let queue = Mutex::new(items.into_iter().enumerate());
    let work = || {
        let mut done = Vec::new();
        loop {
            let next = queue.lock().unwrap_or_else(|e| e.into_inner()).next();
            let Some((i, it)) = next else { break };
            done.push((i, catch(|| f(it))));
        }
        done
    };
    let mut results: Vec<Option<CResult<()>>> = (0..n).map(|_| None).collect();
    std::thread::scope(|scope| {
        let workers: Vec<_> = (1..threads)
            .filter_map(|_| std::thread::Builder::new().name("citra-step".into()).stack_size(WORKER_STACK).spawn_scoped(scope, work).ok())
            .collect();
        let mut all = work();
        for w in workers {
            // A worker's own panics are caught per item; join fails only if
            // the bookkeeping itself panicked, and its items stay None.
            all.extend(w.join().unwrap_or_default());
        }
        for (i, r) in all {
            results[i] = Some(r);
        }
    });
    results
        .into_iter()
        .map(|r| r.unwrap_or_else(|| Err(CError::new(citra_status::Panic, "internal error (please report): a worker thread ended early"))))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_item_runs_once_in_order_and_a_panic_is_its_own_status() {
        for threads in [1, 2, 3, 8] {
            let hits: Vec<std::sync::atomic::AtomicUsize> = (0..20).map(|_| Default::default()).collect();
            let items: Vec<usize> = (0..20).collect();
            let r = run_parallel(items, threads, |i| {
                hits[i].fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                match i {
                    7 => panic!("item seven"),
                    11 => Err(CError::new(citra_status::Inference, "eleven")),
                    _ => Ok(()),
                }
            });
            assert!(hits.iter().all(|h| h.load(std::sync::atomic::Ordering::Relaxed) == 1), "threads {threads}");
            for (i, r) in r.iter().enumerate() {
                match i {
                    7 => assert!(matches!(r, Err(e) if e.status == citra_status::Panic && e.message.contains("item seven"))),
                    11 => assert!(matches!(r, Err(e) if e.status == citra_status::Inference)),
                    _ => assert!(r.is_ok(), "item {i}"),
                }
            }
        }
    }

    #[test]
    fn thread_counts_are_bounded_by_the_scenes() {
        assert_eq!(threads_for(4, 2), 2);
        assert_eq!(threads_for(1, 9), 1);
        assert_eq!(threads_for(3, 9), 3);
        assert!(threads_for(0, 64) >= 1);
        assert_eq!(threads_for(0, 1), 1);
    }
}
