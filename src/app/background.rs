//! Work the window asks for every frame but must not wait on: the compare view's CPU renders
//! and changed triangles, which take from milliseconds to seconds by the size of the painting.
//!
//! [`Latest`] keeps one result and at most one job in flight, for a key (what the result is
//! of: a pair of snapshots, a view). While the key keeps changing, as it does every frame of a
//! pan or a slider drag, the keys in between are skipped: when the running job ends, the next
//! request starts the newest key. So a drag never piles up threads, and the window shows the
//! last result (marked stale) or a word that it is working until the one it wants is there.

use std::sync::Arc;
use std::sync::mpsc::{self, Receiver, TryRecvError};

/// A job's result for one key, computed on a thread of its own.
pub struct Latest<K, T> {
    ready: Option<(K, Arc<T>)>,
    running: Option<(K, Receiver<T>)>,
    /// The key whose job panicked (or could not start): not tried again until the key changes.
    failed: Option<K>,
}

impl<K, T> Default for Latest<K, T> {
    fn default() -> Self {
        Latest {
            ready: None,
            running: None,
            failed: None,
        }
    }
}

/// What [`Latest::request`] has for the key asked for.
pub enum Wanted<'a, T> {
    /// The result for that key.
    Ready(&'a Arc<T>),
    /// Still computing; the last result, of another key, if there is one.
    Pending(Option<&'a Arc<T>>),
    /// Its job panicked.
    Failed,
}

impl<K: Clone + PartialEq, T: Send + 'static> Latest<K, T> {
    /// Collects a finished job, and starts `job` for `key` unless its result is there, it is
    /// already running, another job is still running (then a later request starts it) or it
    /// failed before. `wake` runs on the job's thread when it is done (to repaint the window).
    pub fn request(
        &mut self,
        key: &K,
        job: impl FnOnce() -> T + Send + 'static,
        wake: impl FnOnce() + Send + 'static,
    ) -> Wanted<'_, T> {
        self.poll();
        let failed = self.failed.as_ref() == Some(key);
        let ready = self.ready.as_ref().is_some_and(|(k, _)| k == key);
        if self.running.is_none() && !ready && !failed {
            self.start(key.clone(), job, wake);
        }
        if failed {
            return Wanted::Failed;
        }
        match &self.ready {
            Some((k, t)) if k == key => Wanted::Ready(t),
            other => Wanted::Pending(other.as_ref().map(|(_, t)| t)),
        }
    }

    /// Whether a job is still running.
    pub fn is_running(&self) -> bool {
        self.running.is_some()
    }

    fn poll(&mut self) {
        let Some((key, rx)) = &self.running else {
            return;
        };
        match rx.try_recv() {
            Ok(t) => {
                self.ready = Some((key.clone(), Arc::new(t)));
                self.running = None;
            }
            Err(TryRecvError::Empty) => {}
            Err(TryRecvError::Disconnected) => {
                self.failed = Some(key.clone());
                self.running = None;
            }
        }
    }

    fn start(
        &mut self,
        key: K,
        job: impl FnOnce() -> T + Send + 'static,
        wake: impl FnOnce() + Send + 'static,
    ) {
        let (tx, rx) = mpsc::channel();
        let spawned = std::thread::Builder::new()
            .name("tripaint-background".into())
            .spawn(move || {
                // Wakes the window even when the job panics, so that it shows the failure;
                // declared first, so dropped last: after `tx`, whose drop tells of a panic.
                let _wake = OnDrop(Some(wake));
                let tx = tx;
                let _ = tx.send(job());
            });
        self.failed = None;
        match spawned {
            Ok(_) => self.running = Some((key, rx)),
            Err(_) => self.failed = Some(key),
        }
    }
}

/// Runs its function when dropped, unwinding included.
struct OnDrop<F: FnOnce()>(Option<F>);

impl<F: FnOnce()> Drop for OnDrop<F> {
    fn drop(&mut self) {
        if let Some(f) = self.0.take() {
            f();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::mpsc::Sender;
    use std::time::{Duration, Instant};

    /// A job that returns `value` once the test lets it go.
    fn gated(value: u32) -> (impl FnOnce() -> u32 + Send + 'static, Sender<()>) {
        let (go, wait) = mpsc::channel::<()>();
        (
            move || {
                let _ = wait.recv();
                value
            },
            go,
        )
    }

    /// Requests `key` until its job is over, with a job that must not start.
    fn settle(l: &mut Latest<u32, u32>, key: u32) {
        let start = Instant::now();
        while l.is_running() {
            assert!(start.elapsed() < Duration::from_secs(10), "the job hangs");
            std::thread::sleep(Duration::from_millis(1));
            l.poll();
        }
        let _ = l.request(&key, || unreachable!("started again"), || {});
    }

    fn ready(w: Wanted<'_, u32>) -> Option<u32> {
        match w {
            Wanted::Ready(t) => Some(**t),
            _ => None,
        }
    }

    fn stale(w: Wanted<'_, u32>) -> Option<Option<u32>> {
        match w {
            Wanted::Pending(t) => Some(t.map(|t| **t)),
            _ => None,
        }
    }

    #[test]
    fn keys_asked_for_while_a_job_runs_are_skipped_for_the_newest() {
        let mut l = Latest::<u32, u32>::default();
        let (job, go1) = gated(10);
        assert_eq!(stale(l.request(&1, job, || {})), Some(None));
        // Keys 2 and 3 come while 1 runs: neither starts.
        for k in [2, 3] {
            let w = l.request(&k, || unreachable!("a second job beside the first"), || {});
            assert_eq!(stale(w), Some(None));
        }
        go1.send(()).unwrap();
        settle(&mut l, 1);
        assert_eq!(ready(l.request(&1, || unreachable!(), || {})), Some(10));
        // The newest key starts next, and meanwhile the last result shows, stale.
        let (job, go3) = gated(30);
        assert_eq!(stale(l.request(&3, job, || {})), Some(Some(10)));
        go3.send(()).unwrap();
        settle(&mut l, 3);
        assert_eq!(ready(l.request(&3, || unreachable!(), || {})), Some(30));
    }

    #[test]
    fn a_job_that_panics_is_reported_once_and_not_retried_for_its_key() {
        let mut l = Latest::<u32, u32>::default();
        let _ = l.request(&1, || panic!("the job fails"), || {});
        settle(&mut l, 1);
        assert!(matches!(
            l.request(&1, || unreachable!("retried"), || {}),
            Wanted::Failed
        ));
        // Another key is tried.
        let _ = l.request(&2, || 20, || {});
        settle(&mut l, 2);
        assert_eq!(ready(l.request(&2, || unreachable!(), || {})), Some(20));
    }

    #[test]
    fn wake_runs_when_the_job_is_done() {
        let mut l = Latest::<u32, u32>::default();
        let (tx, rx) = mpsc::channel();
        let _ = l.request(&1, || 5, move || tx.send(()).unwrap());
        rx.recv_timeout(Duration::from_secs(10)).expect("woken");
        assert_eq!(ready(l.request(&1, || unreachable!(), || {})), Some(5));
    }

    #[test]
    fn wake_runs_when_the_job_panics() {
        let mut l = Latest::<u32, u32>::default();
        let (tx, rx) = mpsc::channel();
        let _ = l.request(&1, || panic!("the job fails"), move || tx.send(()).unwrap());
        rx.recv_timeout(Duration::from_secs(10)).expect("woken");
        assert!(matches!(
            l.request(&1, || unreachable!(), || {}),
            Wanted::Failed
        ));
    }
}
