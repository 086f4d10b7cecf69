//! A bounded pool of interchangeable resources (the model's ONNX Runtime
//! sessions): a caller takes an idle one, or opens a new one while fewer
//! than the bound exist, or waits until one is given back.

use std::sync::{Condvar, Mutex, MutexGuard};

use crate::error::Result;

pub(crate) struct Pool<T> {
    state: Mutex<State<T>>,
    returned: Condvar,
    max: usize,
}

struct State<T> {
    idle: Vec<T>,
    open: usize,
}

impl<T> Pool<T> {
    /// A pool holding `first`, allowed `max` (at least 1) in all.
    pub fn new(first: T, max: usize) -> Pool<T> {
        Pool { state: Mutex::new(State { idle: vec![first], open: 1 }), returned: Condvar::new(), max: max.max(1) }
    }

    pub fn max(&self) -> usize {
        self.max
    }

    /// How many exist, idle or taken.
    pub fn open(&self) -> usize {
        self.lock().open
    }

    fn lock(&self) -> MutexGuard<'_, State<T>> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// An idle one; else a new one from `open_new` (called outside the
    /// lock, so other callers go on meanwhile) while fewer than `max`
    /// exist; else the next one given back. A failed `open_new` frees its
    /// place and is returned.
    pub fn take(&self, open_new: impl FnOnce() -> Result<T>) -> Result<T> {
        let mut st = self.lock();
        loop {
            if let Some(t) = st.idle.pop() {
                return Ok(t);
            }
            if st.open < self.max {
                st.open += 1;
                drop(st);
                return open_new().inspect_err(|_| self.lock().open -= 1);
            }
            st = self.returned.wait(st).unwrap_or_else(|e| e.into_inner());
        }
    }

    /// Returns a taken one (one lost to a panic is simply gone: `open`
    /// stays counted, so at worst the pool serves with one fewer).
    pub fn give_back(&self, t: T) {
        self.lock().idle.push(t);
        self.returned.notify_one();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::Error;
    use std::sync::Arc;

    #[test]
    fn reuses_idle_then_opens_up_to_the_bound() {
        let p = Pool::new(0u32, 2);
        let a = p.take(|| panic!("one is idle")).unwrap();
        assert_eq!(a, 0);
        let b = p.take(|| Ok(1)).unwrap();
        assert_eq!((b, p.open()), (1, 2));
        p.give_back(a);
        assert_eq!(p.take(|| panic!("one is idle")).unwrap(), 0);
    }

    #[test]
    fn a_failed_open_frees_its_place() {
        let p = Pool::new(0u32, 2);
        let _a = p.take(|| unreachable!()).unwrap();
        assert!(p.take(|| Err(Error::invalid("no"))).is_err());
        assert_eq!(p.open(), 1);
        assert_eq!(p.take(|| Ok(5)).unwrap(), 5);
    }

    #[test]
    fn past_the_bound_a_caller_waits_for_one_given_back() {
        let p = Arc::new(Pool::new(7u32, 1));
        let held = p.take(|| unreachable!()).unwrap();
        let q = p.clone();
        let waiter = std::thread::spawn(move || q.take(|| panic!("over the bound")).unwrap());
        std::thread::sleep(std::time::Duration::from_millis(50));
        assert!(!waiter.is_finished(), "took one while none was idle");
        p.give_back(held);
        assert_eq!(waiter.join().unwrap(), 7);
        assert_eq!(p.open(), 1);
    }
}
