//! A second thread for the recorder of a lone run, and the queue between the two.
//!
//! A run integrates (right-hand sides, implicit solves, step control) and records (per sample: the interpolant,
//! the applied torque again, `M(q)` for `V`, both tips); on the thesis run recording is about two fifths of the
//! time. A run simulated alone on a machine with a free core (`armctl run`, `armctl bench sim`, the studio) can
//! record on that core while the integrator goes on: the integrator hands every accepted step to a bounded queue
//! ([`Ring`]) and the recorder works through the steps in order. Both sides run the same code on the same numbers
//! in the same order as a sequential run, so the trajectory is the same to the bit.
//!
//! The recorder's side runs on one helper thread per process, started on first use ([`lease`]). On the 2-core VMs
//! measured, a thread woken from sleep started after about 85 us (a tenth of the thesis run) and spawning a thread
//! took about 90 us, so the helper is kept, and after each job it spins for [`SPIN`] before it sleeps: back-to-back
//! runs find it awake. A run that finds it leased (another thread's run has it) or cannot start it runs
//! sequentially; a sweep, whose runs already keep every core busy, never asks.

use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::thread::Thread;
use std::time::{Duration, Instant};

/// How long the helper spins for the next job before it sleeps.
pub const SPIN: Duration = Duration::from_millis(20);

/// Spins of a waiting side between looks at the clock or yields.
const SPINS_PER_YIELD: u32 = 4096;

type Job = Box<dyn FnOnce() + Send + 'static>;

/// One round of a waiting side's loop: a spin hint, and a yield every [`SPINS_PER_YIELD`] rounds.
fn back_off(spins: &mut u32) {
    *spins = spins.wrapping_add(1);
    if spins.is_multiple_of(SPINS_PER_YIELD) {
        std::thread::yield_now();
    } else {
        std::hint::spin_loop();
    }
}

/// What the lessee and the helper share.
struct Shared {
    /// The posted job, taken by the helper.
    job: Mutex<Option<Job>>,
    /// Jobs posted so far.
    posted: AtomicU64,
    /// Jobs finished so far.
    finished: AtomicU64,
    /// Whether a [`Lease`] is out.
    leased: AtomicBool,
}

struct Helper {
    shared: Arc<Shared>,
    thread: Thread,
    /// The process that started the thread: a child made by `fork` (Python's `multiprocessing`, for one) inherits
    /// this value but not the thread, and must not post jobs nobody will run.
    process: u32,
}

/// The process's helper thread (`None`: it could not be started).
fn helper() -> Option<&'static Helper> {
    static HELPER: OnceLock<Option<Helper>> = OnceLock::new();
    HELPER
        .get_or_init(|| {
            // On one core the two sides would take turns, each spinning through the other's time slices.
            if std::thread::available_parallelism().map_or(1, |n| n.get()) < 2 {
                return None;
            }
            let shared = Arc::new(Shared {
                job: Mutex::new(None),
                posted: AtomicU64::new(0),
                finished: AtomicU64::new(0),
                leased: AtomicBool::new(false),
            });
            let served = Arc::clone(&shared);
            std::thread::Builder::new()
                .name("armctl-recorder".into())
                .spawn(move || serve(&served))
                .ok()
                .map(|h| Helper {
                    shared,
                    thread: h.thread().clone(),
                    process: std::process::id(),
                })
        })
        .as_ref()
}

/// The helper's loop: wait for a job (spinning for [`SPIN`] after the last one, then asleep), run it, count it.
fn serve(sh: &Shared) {
    let mut done = 0;
    loop {
        let since = Instant::now();
        let mut spins = 0u32;
        while sh.posted.load(Ordering::Acquire) == done {
            spins = spins.wrapping_add(1);
            if spins.is_multiple_of(SPINS_PER_YIELD) && since.elapsed() > SPIN {
                // `unpark` before `park` makes `park` return at once, so a job posted in between is not missed.
                std::thread::park();
            } else {
                std::hint::spin_loop();
            }
        }
        let job = sh.job.lock().unwrap_or_else(|e| e.into_inner()).take();
        if let Some(job) = job {
            // The job catches its own panics (`Lease::pair`); it cannot unwind into this loop.
            job();
        }
        done += 1;
        sh.finished.store(done, Ordering::Release);
    }
}

/// The right to run one job on the helper thread; returned by [`lease`].
pub struct Lease {
    helper: &'static Helper,
}

/// The helper thread when it is free (starting it on first use); `None` when another thread's run holds it, when
/// the machine has one core, when the thread cannot be started, or in a child process forked after it started
/// (which has no such thread).
pub fn lease() -> Option<Lease> {
    let helper = helper()?;
    if helper.process != std::process::id() {
        return None;
    }
    helper
        .shared
        .leased
        .compare_exchange(false, true, Ordering::Acquire, Ordering::Relaxed)
        .ok()
        .map(|_| Lease { helper })
}

impl Drop for Lease {
    fn drop(&mut self) {
        self.helper.shared.leased.store(false, Ordering::Release);
    }
}

/// Waits until the helper has finished job `ticket` (on drop, so also while `main` unwinds).
struct WaitFor<'a> {
    shared: &'a Shared,
    ticket: u64,
}

impl Drop for WaitFor<'_> {
    fn drop(&mut self) {
        let mut spins = 0u32;
        while self.shared.finished.load(Ordering::Acquire) < self.ticket {
            back_off(&mut spins);
        }
    }
}

impl Lease {
    /// Runs `side` on the helper thread while `main` runs on this one, and returns both results once both have
    /// finished. A panic of either is resumed here after both have finished. The two must not wait for each other
    /// without a way out: a [`Ring`]'s ends tell the other side when one stops.
    pub fn pair<A, B: Send>(
        self,
        main: impl FnOnce() -> A,
        side: impl FnOnce() -> B + Send,
    ) -> (A, B) {
        let shared = &*self.helper.shared;
        let mut result: Option<std::thread::Result<B>> = None;
        let slot = &mut result;
        let job: Box<dyn FnOnce() + Send + '_> = Box::new(move || {
            *slot = Some(catch_unwind(AssertUnwindSafe(side)));
        });
        // SAFETY: only the lifetime is changed. The job borrows `result` and whatever `side` borrows, all of which
        // outlive this call; `wait` below does not let the call return, normally or by unwinding, before the
        // helper has finished the job (the helper runs the posted job and nothing else, catching its panics), and
        // `result` is read only after that.
        let job: Job = unsafe {
            std::mem::transmute::<Box<dyn FnOnce() + Send + '_>, Box<dyn FnOnce() + Send + 'static>>(
                job,
            )
        };
        *shared.job.lock().unwrap_or_else(|e| e.into_inner()) = Some(job);
        let ticket = shared.posted.fetch_add(1, Ordering::AcqRel) + 1;
        self.helper.thread.unpark();
        let wait = WaitFor { shared, ticket };
        let a = main();
        drop(wait);
        match result {
            Some(Ok(b)) => (a, b),
            Some(Err(panic)) => resume_unwind(panic),
            None => unreachable!("the helper finished the job, which always stores its result"),
        }
    }
}

/// A bounded single-producer single-consumer queue of fixed-size messages of `f64`s (stored as bits in atomics, so
/// that both ends are safe code). The producer's end ([`Producer`]) closes the queue when dropped and the
/// consumer's end ([`Consumer`]) marks it abandoned, so that neither side waits for a side that has stopped.
pub struct Ring {
    words: Box<[AtomicU64]>,
    stride: usize,
    slots: usize,
    /// Messages taken by the consumer.
    head: AtomicUsize,
    /// Messages published by the producer.
    tail: AtomicUsize,
    /// The producer has stopped: nothing more will be published.
    closed: AtomicBool,
    /// The consumer has stopped: nothing more will be taken.
    abandoned: AtomicBool,
}

impl Ring {
    /// A queue of `slots` messages of `stride` numbers each (allocated here, once).
    pub fn new(stride: usize, slots: usize) -> Self {
        Self {
            words: (0..stride * slots).map(|_| AtomicU64::new(0)).collect(),
            stride,
            slots,
            head: AtomicUsize::new(0),
            tail: AtomicUsize::new(0),
            closed: AtomicBool::new(false),
            abandoned: AtomicBool::new(false),
        }
    }

    /// The two ends (call once).
    pub fn ends(&self) -> (Producer<'_>, Consumer<'_>) {
        (Producer { ring: self }, Consumer { ring: self })
    }
}

/// The publishing end of a [`Ring`].
pub struct Producer<'r> {
    ring: &'r Ring,
}

impl Producer<'_> {
    /// Publishes `msg` (`stride` numbers), waiting while the queue is full; `false` (nothing published) when the
    /// consumer has stopped.
    pub fn push(&mut self, msg: &[f64]) -> bool {
        let r = self.ring;
        debug_assert_eq!(msg.len(), r.stride);
        let tail = r.tail.load(Ordering::Relaxed);
        let mut spins = 0u32;
        loop {
            if r.abandoned.load(Ordering::Acquire) {
                return false;
            }
            if tail - r.head.load(Ordering::Acquire) < r.slots {
                break;
            }
            back_off(&mut spins);
        }
        let at = (tail % r.slots) * r.stride;
        for (w, x) in r.words[at..at + r.stride].iter().zip(msg) {
            w.store(x.to_bits(), Ordering::Relaxed);
        }
        r.tail.store(tail + 1, Ordering::Release);
        true
    }
}

impl Drop for Producer<'_> {
    fn drop(&mut self) {
        self.ring.closed.store(true, Ordering::Release);
    }
}

/// The taking end of a [`Ring`].
pub struct Consumer<'r> {
    ring: &'r Ring,
}

impl Consumer<'_> {
    /// Takes the next message into `msg` (`stride` numbers), waiting while the queue is empty and open; `false`
    /// when the producer has stopped and every message it published has been taken.
    pub fn pop(&mut self, msg: &mut [f64]) -> bool {
        let r = self.ring;
        debug_assert_eq!(msg.len(), r.stride);
        let head = r.head.load(Ordering::Relaxed);
        let mut spins = 0u32;
        loop {
            if r.tail.load(Ordering::Acquire) > head {
                break;
            }
            // The producer publishes before it closes: after seeing `closed`, a last look at `tail` is final.
            if r.closed.load(Ordering::Acquire) && r.tail.load(Ordering::Acquire) == head {
                return false;
            }
            back_off(&mut spins);
        }
        let at = (head % r.slots) * r.stride;
        for (x, w) in msg.iter_mut().zip(&r.words[at..at + r.stride]) {
            *x = f64::from_bits(w.load(Ordering::Relaxed));
        }
        r.head.store(head + 1, Ordering::Release);
        true
    }
}

impl Drop for Consumer<'_> {
    fn drop(&mut self) {
        self.ring.abandoned.store(true, Ordering::Release);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The helper, waiting while other tests hold it.
    fn wait_for_lease() -> Lease {
        for _ in 0..2000 {
            if let Some(l) = lease() {
                return l;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        panic!("the helper thread never became free");
    }

    /// Every message arrives once, in order, through a queue much smaller than the stream, with both ends on
    /// their own threads.
    #[test]
    fn a_small_ring_carries_a_long_stream_in_order() {
        let lease = wait_for_lease();
        let ring = Ring::new(3, 4);
        let (mut tx, mut rx) = ring.ends();
        let (sent, got) = lease.pair(
            move || {
                let mut n = 0;
                for k in 0..10_000 {
                    let x = k as f64;
                    if tx.push(&[x, -x, 0.5 * x]) {
                        n += 1;
                    }
                }
                n
            },
            move || {
                let mut msg = [0.0; 3];
                let mut k = 0;
                while rx.pop(&mut msg) {
                    let x = k as f64;
                    assert_eq!(msg, [x, -x, 0.5 * x]);
                    k += 1;
                }
                k
            },
        );
        assert_eq!((sent, got), (10_000, 10_000));
    }

    /// A consumer that stops early releases a producer blocked on a full queue, and a producer that stops early
    /// ends the consumer's loop; a panic on the helper reaches the caller after both sides have finished.
    #[test]
    fn either_side_stopping_releases_the_other() {
        let lease = wait_for_lease();
        let ring = Ring::new(1, 2);
        let (mut tx, mut rx) = ring.ends();
        let (sent, got) = lease.pair(
            move || (0..1000).take_while(|&k| tx.push(&[k as f64])).count(),
            move || {
                let mut msg = [0.0];
                (0..5).filter(|_| rx.pop(&mut msg)).count()
            },
        );
        assert_eq!(got, 5);
        assert!((5..=7).contains(&sent), "{sent}");

        let lease = wait_for_lease();
        let ring = Ring::new(1, 2);
        let (tx, mut rx) = ring.ends();
        let caught = catch_unwind(AssertUnwindSafe(|| {
            lease.pair(
                move || drop(tx),
                move || {
                    let mut msg = [0.0];
                    if !rx.pop(&mut msg) {
                        panic!("closed");
                    }
                },
            )
        }));
        assert!(caught.is_err());
        // The lease was returned while unwinding: the helper serves the next run.
        drop(wait_for_lease());
    }
}
