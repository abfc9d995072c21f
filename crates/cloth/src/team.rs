//! The threads that step a cloth: a team whose helpers wait for the next hand-over by spinning
//! for a short while before they block, so that the four hand-overs of every substep find them
//! awake.
//!
//! A substep hands work to the other threads four times and each hand-over lasts tens of
//! microseconds, so how a waiting thread waits decides the speed-up. rayon's idle threads
//! give their core away (`sched_yield`) before they sleep: on a 2-core machine with any
//! other runnable process (measured with two `nice 19` busy loops) the bundled curtain then
//! stepped *slower* on 2 threads than on 1 (0.9×), while two independent copies still ran at
//! full speed. A helper here spins (`spin_loop`) for up to [`SPIN`], keeping its core, and only
//! then blocks on a condition variable; a blocked thread that is woken is scheduled ahead of a
//! low-priority one at once.
//!
//! Work is handed out by [`Team::for_each`]: the items are split into one contiguous block per
//! member by weight (the calling thread is member 0), so the same bands and rows stay on the
//! same thread from substep to substep; a member that finishes its block takes the items left
//! in the others', from their ends. Items are independent, so who runs which cannot change a
//! result.
//!
//! Teams are leased ([`lease`]) for one `step` and given back for reuse, so concurrent steps
//! (tests, several scenes at once) each get their own and threads are made once.

#![allow(unsafe_code)]

use std::any::Any;
use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering::SeqCst};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How long a waiting thread spins before it blocks: longer than a substep's waits between
/// hand-overs (a few µs to tens of µs), shorter than the caller's work between frames.
pub(crate) const SPIN: Duration = Duration::from_micros(100);

/// A task as the helpers see it: a pointer to the caller's closure with its lifetime erased.
#[derive(Clone, Copy)]
struct TaskRef(*const (dyn Fn(usize) + Sync + 'static));

// SAFETY: the closure behind the pointer is `Sync`, so calling it from another thread is
// allowed; `Team::run` keeps it alive until every helper is done with it (see there).
unsafe impl Send for TaskRef {}

struct Shared {
    /// Bumped once per task (and at shutdown); a helper runs a task when it sees a new value.
    epoch: AtomicU64,
    task: Mutex<Option<TaskRef>>,
    /// Helpers that have not yet finished the current task.
    running: AtomicUsize,
    stop: AtomicBool,
    /// The first panic of a helper in the current task, re-raised in the caller.
    panic: Mutex<Option<Box<dyn Any + Send>>>,
    /// Threads blocked on `wake` (helpers waiting for a task, the caller for the helpers).
    sleepers: AtomicUsize,
    lock: Mutex<()>,
    wake: Condvar,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // The data behind these locks stays consistent whatever panicked while one was held.
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

impl Shared {
    /// Spins until `ready`, for up to [`SPIN`], then blocks until a `notify` finds it ready.
    fn wait_until(&self, ready: impl Fn() -> bool) {
        let start = Instant::now();
        loop {
            for _ in 0..64 {
                if ready() {
                    return;
                }
                std::hint::spin_loop();
            }
            if start.elapsed() > SPIN {
                break;
            }
        }
        let mut guard = lock(&self.lock);
        // With `notify`'s order (change, then look for sleepers) either it sees this sleeper
        // or this sees the change: no wake-up is lost.
        self.sleepers.fetch_add(1, SeqCst);
        while !ready() {
            guard = self
                .wake
                .wait(guard)
                .unwrap_or_else(PoisonError::into_inner);
        }
        self.sleepers.fetch_sub(1, SeqCst);
    }

    /// Wakes the blocked waiters after a change they may be waiting for.
    fn notify(&self) {
        if self.sleepers.load(SeqCst) > 0 {
            let _guard = lock(&self.lock);
            self.wake.notify_all();
        }
    }
}

/// A calling thread and `size − 1` helper threads.
pub(crate) struct Team {
    shared: Arc<Shared>,
    helpers: Vec<JoinHandle<()>>,
}

impl Team {
    /// A team of `size` members (at least 1); `Err` when the system refuses a thread.
    pub(crate) fn new(size: usize) -> std::io::Result<Team> {
        let shared = Arc::new(Shared {
            epoch: AtomicU64::new(0),
            task: Mutex::new(None),
            running: AtomicUsize::new(0),
            stop: AtomicBool::new(false),
            panic: Mutex::new(None),
            sleepers: AtomicUsize::new(0),
            lock: Mutex::new(()),
            wake: Condvar::new(),
        });
        let mut team = Team {
            shared,
            helpers: Vec::new(),
        };
        for member in 1..size.max(1) {
            let shared = Arc::clone(&team.shared);
            let handle = std::thread::Builder::new()
                .name(format!("cloth-{member}"))
                .spawn(move || helper(&shared, member))?;
            team.helpers.push(handle);
        }
        Ok(team)
    }

    /// Members, the calling thread included.
    pub(crate) fn size(&self) -> usize {
        self.helpers.len() + 1
    }

    /// Calls `task(member)` once for every member, the calling thread being member 0, and
    /// returns when all have returned. A panic in any of them is raised here, after all have
    /// returned.
    fn run(&self, task: &(dyn Fn(usize) + Sync)) {
        let s = &*self.shared;
        if self.helpers.is_empty() {
            task(0);
            return;
        }
        let erased: *const (dyn Fn(usize) + Sync + '_) = task;
        // SAFETY: only the lifetime changes. The pointer is used by the helpers only between
        // the epoch bump below and their decrement of `running`, and this function returns (or
        // unwinds) only after `running` is 0, so `task` outlives every use.
        let erased = unsafe {
            std::mem::transmute::<
                *const (dyn Fn(usize) + Sync + '_),
                *const (dyn Fn(usize) + Sync + 'static),
            >(erased)
        };
        *lock(&s.task) = Some(TaskRef(erased));
        s.running.store(self.helpers.len(), SeqCst);
        s.epoch.fetch_add(1, SeqCst);
        s.notify();
        let own = catch_unwind(AssertUnwindSafe(|| task(0)));
        s.wait_until(|| s.running.load(SeqCst) == 0);
        *lock(&s.task) = None;
        if let Err(payload) = own {
            resume_unwind(payload);
        }
        if let Some(payload) = lock(&s.panic).take() {
            resume_unwind(payload);
        }
    }

    /// Calls `job` on every item once, on the team's threads. Member m first takes the items
    /// of its own contiguous block (the blocks split the total `weight` evenly), in order,
    /// then whatever is left of the other blocks, from their ends.
    pub(crate) fn for_each<T: Send>(
        &self,
        items: Vec<T>,
        weight: impl Fn(&T) -> usize,
        job: impl Fn(T) + Sync,
    ) {
        let size = self.size();
        if size == 1 || items.len() <= 1 {
            items.into_iter().for_each(job);
            return;
        }
        let starts = block_starts(&items.iter().map(&weight).collect::<Vec<_>>(), size);
        let slots: Vec<Mutex<Option<T>>> = items.into_iter().map(|t| Mutex::new(Some(t))).collect();
        let take = |k: usize| lock(&slots[k]).take();
        self.run(&|member| {
            for k in starts[member]..starts[member + 1] {
                if let Some(item) = take(k) {
                    job(item);
                }
            }
            for other in (1..size).map(|d| (member + d) % size) {
                for k in (starts[other]..starts[other + 1]).rev() {
                    if let Some(item) = take(k) {
                        job(item);
                    }
                }
            }
        });
    }

    /// Calls `f(first index, chunk)` on `a` in chunks of `chunk` items, on the team's threads.
    pub(crate) fn for_chunks<A: Send>(
        &self,
        a: &mut [A],
        chunk: usize,
        f: impl Fn(usize, &mut [A]) + Sync,
    ) {
        let chunk = chunk.max(1);
        let items: Vec<_> = a.chunks_mut(chunk).enumerate().collect();
        self.for_each(items, |(_, c)| c.len(), |(k, c)| f(k * chunk, c));
    }

    /// The same over two slices of equal length, chunk by chunk.
    pub(crate) fn for_chunks2<A: Send, B: Send>(
        &self,
        a: &mut [A],
        b: &mut [B],
        chunk: usize,
        f: impl Fn(usize, &mut [A], &mut [B]) + Sync,
    ) {
        debug_assert_eq!(a.len(), b.len());
        let chunk = chunk.max(1);
        let items: Vec<_> = a
            .chunks_mut(chunk)
            .zip(b.chunks_mut(chunk))
            .enumerate()
            .collect();
        self.for_each(
            items,
            |(_, (a, _))| a.len(),
            |(k, (a, b))| f(k * chunk, a, b),
        );
    }
}

impl Drop for Team {
    fn drop(&mut self) {
        let s = &*self.shared;
        s.stop.store(true, SeqCst);
        s.epoch.fetch_add(1, SeqCst);
        s.notify();
        for handle in self.helpers.drain(..) {
            // A helper catches every panic of a task, so it only ends by returning.
            let _ = handle.join();
        }
    }
}

fn helper(s: &Shared, member: usize) {
    let mut seen = 0;
    loop {
        s.wait_until(|| s.epoch.load(SeqCst) != seen);
        seen = s.epoch.load(SeqCst);
        if s.stop.load(SeqCst) {
            return;
        }
        let task = *lock(&s.task);
        if let Some(task) = task {
            // SAFETY: `Team::run` keeps the closure alive until `running` reaches 0, which
            // happens only after this call returns.
            let result = catch_unwind(AssertUnwindSafe(|| unsafe { (*task.0)(member) }));
            if let Err(payload) = result {
                lock(&s.panic).get_or_insert(payload);
            }
        }
        if s.running.fetch_sub(1, SeqCst) == 1 {
            s.notify();
        }
    }
}

/// Where each member's block starts (and, last, the end): block m holds the items whose
/// weight before them is at least m/size of the total (all the same when every weight is 0).
fn block_starts(weights: &[usize], size: usize) -> Vec<usize> {
    let total: usize = weights.iter().sum();
    let mut starts = Vec::with_capacity(size + 1);
    let mut before = 0usize;
    let mut k = 0;
    for member in 0..size {
        if total == 0 {
            k = k.max(weights.len() * member / size);
        } else {
            while k < weights.len() && before * size < member * total {
                before += weights[k];
                k += 1;
            }
        }
        starts.push(k);
    }
    starts.push(weights.len());
    starts
}

/// Idle teams, kept for the next lease.
static IDLE: Mutex<Vec<Team>> = Mutex::new(Vec::new());

/// A team of `size` threads for the caller's use until the lease is dropped (`None` when
/// `size` ≤ 1 or no thread could be made: the caller then runs alone, with the same result).
pub(crate) fn lease(size: usize) -> Option<Lease> {
    if size <= 1 {
        return None;
    }
    let mut idle = lock(&IDLE);
    let team = match idle.iter().position(|t| t.size() == size) {
        Some(k) => idle.swap_remove(k),
        None => {
            drop(idle);
            Team::new(size).ok()?
        }
    };
    Some(Lease { team: Some(team) })
}

/// A leased team; dropping it gives the team back.
pub(crate) struct Lease {
    team: Option<Team>,
}

impl std::ops::Deref for Lease {
    type Target = Team;
    fn deref(&self) -> &Team {
        self.team
            .as_ref()
            .expect("a lease holds its team until dropped")
    }
}

impl Drop for Lease {
    fn drop(&mut self) {
        if let Some(team) = self.team.take() {
            lock(&IDLE).push(team);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicUsize;

    #[test]
    fn blocks_split_the_weight_evenly_and_cover_every_item() {
        assert_eq!(block_starts(&[1; 8], 2), vec![0, 4, 8]);
        assert_eq!(block_starts(&[5, 5, 6, 6, 5, 6, 5, 5], 2), vec![0, 4, 8]);
        assert_eq!(block_starts(&[10, 1, 1, 1], 2), vec![0, 1, 4]);
        assert_eq!(block_starts(&[], 3), vec![0, 0, 0, 0]);
        assert_eq!(block_starts(&[0, 0, 0, 0], 2), vec![0, 2, 4]);
        assert_eq!(block_starts(&[1, 1], 4), vec![0, 1, 1, 2, 2]);
        for size in 1..6 {
            for n in 0..20 {
                let w: Vec<usize> = (0..n).map(|k| (k * 7) % 5).collect();
                let s = block_starts(&w, size);
                assert_eq!(s.len(), size + 1);
                assert_eq!((s[0], s[size]), (0, n));
                assert!(s.windows(2).all(|p| p[0] <= p[1]), "{w:?} {s:?}");
            }
        }
    }

    #[test]
    fn every_item_runs_exactly_once_on_any_team() {
        for size in 1..=4 {
            let team = Team::new(size).expect("threads");
            assert_eq!(team.size(), size);
            for n in [0, 1, 2, 3, 7, 64, if cfg!(miri) { 100 } else { 1000 }] {
                let hits: Vec<AtomicUsize> = (0..n).map(|_| AtomicUsize::new(0)).collect();
                team.for_each(
                    (0..n).collect(),
                    |&k| k % 3,
                    |k| {
                        hits[k].fetch_add(1, SeqCst);
                    },
                );
                assert!(
                    hits.iter().all(|h| h.load(SeqCst) == 1),
                    "size {size}, {n} items"
                );
            }
        }
    }

    #[test]
    fn chunks_are_written_where_they_belong() {
        let team = Team::new(3).expect("threads");
        let mut a = vec![0usize; 1001];
        let mut b = vec![0usize; 1001];
        team.for_chunks(&mut a, 64, |first, c| {
            for (k, x) in c.iter_mut().enumerate() {
                *x = first + k;
            }
        });
        assert!(a.iter().enumerate().all(|(k, &x)| x == k));
        team.for_chunks2(&mut a, &mut b, 100, |first, a, b| {
            for (k, (a, b)) in a.iter_mut().zip(b.iter_mut()).enumerate() {
                *b = *a * 2 + first + k;
            }
        });
        assert!(b.iter().enumerate().all(|(k, &x)| x == 3 * k));
    }

    #[test]
    fn many_short_hand_overs_and_long_pauses_lose_no_wake_up() {
        let team = Team::new(2).expect("threads");
        let total = AtomicUsize::new(0);
        let rounds = if cfg!(miri) { 200 } else { 20_000 };
        for round in 0..rounds {
            team.for_each(
                vec![1usize; 4],
                |_| 1,
                |x| {
                    total.fetch_add(x, SeqCst);
                },
            );
            // Now and then wait past the spin, so the helper has blocked when work comes.
            if round % (rounds / 10) == 0 {
                std::thread::sleep(SPIN * 3);
            }
        }
        assert_eq!(total.load(SeqCst), 4 * rounds);
    }

    #[test]
    fn a_panic_in_a_job_reaches_the_caller_and_the_team_goes_on() {
        let team = Team::new(2).expect("threads");
        for bad in [0, 3] {
            let result = catch_unwind(AssertUnwindSafe(|| {
                team.for_each(
                    (0..4).collect(),
                    |_| 1,
                    |k: usize| {
                        assert_ne!(k, bad, "job {k} fails");
                    },
                );
            }));
            let payload = result.expect_err("the panic is raised in the caller");
            let message = payload
                .downcast_ref::<String>()
                .cloned()
                .unwrap_or_default();
            assert!(message.contains(&format!("job {bad} fails")), "{message}");
            let count = AtomicUsize::new(0);
            team.for_each(
                (0..8).collect(),
                |_| 1,
                |_: usize| {
                    count.fetch_add(1, SeqCst);
                },
            );
            assert_eq!(count.load(SeqCst), 8);
        }
    }

    #[test]
    fn leases_reuse_idle_teams_and_concurrent_ones_get_their_own() {
        let a = lease(3).expect("a team");
        let b = lease(3).expect("another team while the first is leased");
        assert!(!std::ptr::eq(&*a, &*b));
        assert!(lease(1).is_none());
        drop((a, b));
        let c = lease(3).expect("an idle team");
        assert_eq!(c.size(), 3);
    }
}
