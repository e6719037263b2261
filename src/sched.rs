//! Thread scheduling: the daemon's optional real-time priority (Linux).
//!
//! With `server.realtime_priority = N` (0, the default, leaves everything at the
//! ordinary policy) the daemon runs its engine threads and its runtime's worker
//! threads (the socket tasks: UDP and TCP ingest, the WebSocket writers, REST)
//! under `SCHED_RR` at N. A woken thread of the hit-to-WebSocket path then runs
//! at once instead of waiting out the slice of an ordinary thread that holds
//! the core: on a small machine that wait, not the work, is what makes the
//! latency's tail (docs/performance.md, sixteenth session). Everything else
//! (the recorder, PNG rendering, the runtime's blocking pool, the main thread)
//! keeps the ordinary policy.
//!
//! All of them get the same priority. Workers one above the engines were tried:
//! each datagram then preempted an engine (13,000-14,000 times a second each at
//! 20,000 hits/s), the workers took 470-500 ms of CPU a second each, the two
//! cores were full and the engines fell seconds behind.
//!
//! Real-time threads come before every ordinary process on the machine; the
//! kernel keeps a share of each second for those (its fair server). A daemon
//! short of CPU at this priority takes it from its neighbours rather than from
//! its own queues, which is what a dedicated VTS host wants and a shared one may
//! not.

use std::cell::Cell;

/// The highest `server.realtime_priority`: `SCHED_RR` priorities end at 99,
/// which is left to whatever on the host must come before the daemon.
pub const MAX_REALTIME_PRIORITY: u8 = 98;

/// A thread's scheduling policy, as far as beamfix sets it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Policy {
    /// `SCHED_OTHER` at nice 0's weight: the kernel's fair share.
    Normal,
    /// `SCHED_RR` at this priority (1-99).
    RoundRobin(u8),
}

impl std::fmt::Display for Policy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Policy::Normal => f.write_str("SCHED_OTHER"),
            Policy::RoundRobin(p) => write!(f, "SCHED_RR {p}"),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum SchedError {
    #[error(
        "the kernel refused SCHED_RR {priority}: {reason}; the daemon needs root, \
         CAP_SYS_NICE or an RLIMIT_RTPRIO of at least {priority} for it (systemd: \
         LimitRTPRIO=; docker: --cap-add SYS_NICE --ulimit rtprio=...), or \
         server.realtime_priority = 0"
    )]
    Refused { priority: u8, reason: String },
    #[error(
        "real-time priority {priority} is out of range: 0 (off) or 1-{}",
        MAX_REALTIME_PRIORITY
    )]
    OutOfRange { priority: u8 },
    #[error("real-time thread priorities are supported on Linux only")]
    Unsupported,
}

impl Policy {
    /// The policy `server.realtime_priority` stands for (0 is off; above
    /// [`MAX_REALTIME_PRIORITY`] is refused by the config's validation).
    pub fn of_config(realtime_priority: u8) -> Self {
        match realtime_priority {
            0 => Policy::Normal,
            n => Policy::RoundRobin(n),
        }
    }

    /// The policy `server.realtime_priority` or a bench's `--realtime-priority`
    /// asks for, refused when out of range or not permitted here
    /// ([`Policy::check`]).
    pub fn checked(realtime_priority: u8) -> Result<Self, SchedError> {
        if realtime_priority > MAX_REALTIME_PRIORITY {
            return Err(SchedError::OutOfRange {
                priority: realtime_priority,
            });
        }
        let policy = Self::of_config(realtime_priority);
        policy.check()?;
        Ok(policy)
    }

    /// Tries the policy on a thread of its own, so that a daemon that may not
    /// have it says so when it starts, not in a warning from every thread.
    pub fn check(self) -> Result<(), SchedError> {
        std::thread::spawn(move || enter(self))
            .join()
            .unwrap_or(Err(SchedError::Unsupported))
    }
}

/// Puts the calling thread under `policy` for the rest of its life
/// ([`Policy::Normal`] changes nothing: beamfix never lowers a thread).
///
/// Only for threads beamfix owns (the engines, the runtime's workers, the
/// benchmark's own): a pooled thread would carry the policy into other work.
#[cfg(target_os = "linux")]
pub fn enter(policy: Policy) -> Result<(), SchedError> {
    use thread_priority::{
        set_thread_priority_and_policy, thread_native_id, RealtimeThreadSchedulePolicy,
        ThreadPriority, ThreadPriorityValue, ThreadSchedulePolicy,
    };
    let Policy::RoundRobin(priority) = policy else {
        return Ok(());
    };
    let refused = |reason: String| SchedError::Refused { priority, reason };
    let value = ThreadPriorityValue::try_from(priority).map_err(refused)?;
    set_thread_priority_and_policy(
        thread_native_id(),
        ThreadPriority::Crossplatform(value),
        ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::RoundRobin),
    )
    .map_err(|err| match err {
        thread_priority::Error::OS(code) => {
            refused(std::io::Error::from_raw_os_error(code).to_string())
        }
        other => refused(other.to_string()),
    })
}

#[cfg(not(target_os = "linux"))]
pub fn enter(policy: Policy) -> Result<(), SchedError> {
    match policy {
        Policy::Normal => Ok(()),
        Policy::RoundRobin(_) => Err(SchedError::Unsupported),
    }
}

/// The calling thread's policy ([`Policy::Normal`] for any policy beamfix does
/// not set, such as `SCHED_BATCH`).
#[cfg(target_os = "linux")]
pub fn current_thread() -> Policy {
    use thread_priority::{
        thread_native_id, thread_schedule_policy_param, RealtimeThreadSchedulePolicy,
        ThreadSchedulePolicy,
    };
    match thread_schedule_policy_param(thread_native_id()) {
        Ok((ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::RoundRobin), params)) => {
            Policy::RoundRobin(u8::try_from(params.sched_priority).unwrap_or(u8::MAX))
        }
        _ => Policy::Normal,
    }
}

#[cfg(not(target_os = "linux"))]
pub fn current_thread() -> Policy {
    Policy::Normal
}

/// Puts the calling thread under `policy` and logs a refusal (the daemon
/// checked at start, [`Policy::check`], that it may).
pub fn enter_or_warn(policy: Policy, thread: &str) {
    if let Err(err) = enter(policy) {
        tracing::warn!(thread, error = %err, "thread priority not set");
    }
}

thread_local! {
    static WORKER_POLICY_SET: Cell<bool> = const { Cell::new(false) };
}

/// A multi-threaded tokio runtime whose worker threads run under `workers`.
///
/// The policy is set by each worker itself, the first time it wakes from
/// idleness (tokio calls `on_thread_unpark` on workers only, never on its
/// blocking pool, whose threads keep the ordinary policy).
pub fn runtime(workers: Policy) -> std::io::Result<tokio::runtime::Runtime> {
    let mut builder = tokio::runtime::Builder::new_multi_thread();
    builder.enable_all();
    if workers != Policy::Normal {
        builder.on_thread_unpark(move || {
            WORKER_POLICY_SET.with(|set| {
                if !set.replace(true) {
                    enter_or_warn(workers, "runtime worker");
                }
            });
        });
    }
    builder.build()
}

#[cfg(all(test, target_os = "linux"))]
mod tests {
    use super::*;

    /// Whether this process may use `SCHED_RR` at `p` (root, or a capability):
    /// the tests that need it say so and check nothing else when it may not.
    fn may_use(p: u8) -> bool {
        Policy::RoundRobin(p).check().is_ok()
    }

    #[test]
    fn a_priority_of_zero_is_the_ordinary_policy_and_a_check_leaves_the_caller_alone() {
        assert_eq!(Policy::of_config(0), Policy::Normal);
        assert_eq!(Policy::of_config(10), Policy::RoundRobin(10));
        assert!(Policy::Normal.check().is_ok());
        assert_eq!(Policy::checked(0).expect("off"), Policy::Normal);
        assert!(matches!(
            Policy::checked(99),
            Err(SchedError::OutOfRange { priority: 99 })
        ));
        let _ = Policy::RoundRobin(3).check();
        assert_eq!(current_thread(), Policy::Normal);
    }

    #[test]
    fn a_thread_put_under_round_robin_reads_it_back() {
        if !may_use(5) {
            eprintln!("SCHED_RR not permitted here; nothing to check");
            return;
        }
        std::thread::spawn(|| {
            assert_eq!(current_thread(), Policy::Normal);
            enter(Policy::RoundRobin(5)).expect("permitted");
            assert_eq!(current_thread(), Policy::RoundRobin(5));
        })
        .join()
        .expect("thread");
    }

    #[test]
    fn a_refused_priority_is_an_error_that_names_the_way_to_get_it() {
        // SCHED_RR has no priority 100, whatever the privileges.
        let err = std::thread::spawn(|| enter(Policy::RoundRobin(100)))
            .join()
            .expect("thread")
            .expect_err("refused");
        let text = err.to_string();
        assert!(text.contains("SCHED_RR 100"), "{text}");
        assert!(text.contains("server.realtime_priority = 0"), "{text}");
    }

    #[test]
    fn the_runtime_puts_its_workers_at_the_priority_and_leaves_its_blocking_pool_ordinary() {
        if !may_use(7) {
            eprintln!("SCHED_RR not permitted here; nothing to check");
            return;
        }
        let rt = runtime(Policy::RoundRobin(7)).expect("runtime");
        let (worker, blocking) = rt.block_on(async {
            // A worker sets its policy the first time it wakes from idleness:
            // let the workers idle once.
            tokio::time::sleep(std::time::Duration::from_millis(20)).await;
            let worker = tokio::spawn(async { current_thread() })
                .await
                .expect("task");
            let blocking = tokio::task::spawn_blocking(current_thread)
                .await
                .expect("blocking task");
            (worker, blocking)
        });
        assert_eq!(worker, Policy::RoundRobin(7));
        assert_eq!(blocking, Policy::Normal);
    }
}
