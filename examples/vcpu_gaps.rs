//! How long this machine's CPUs stop: one thread per core (left to the
//! scheduler, which spreads them; not pinned) reads the monotonic clock in a
//! tight loop for a fixed time and counts the gaps between two readings, by
//! length. On bare metal the gaps are interrupts (microseconds); on a virtual
//! machine whose host is busy they include whole milliseconds during which the
//! hypervisor ran something else, and no software on the guest can answer a hit
//! within them. docs/performance.md quotes this probe beside the latency figures.
//!
//! `cargo run --release --example vcpu_gaps [seconds]` (default 10). It keeps
//! every core busy while it runs: run it alone.
//!
//! `cargo run --release --example vcpu_gaps -- wake [gap_us]` measures the other
//! cost of a virtual machine: waking a thread that sleeps. 20,000 times, a
//! sender waits until the sleeper has noted the previous wake-up, then `gap_us`
//! more (default 200, long enough for the sleeper's core to go idle), then
//! unparks it; the sleeper notes how long the wake took. The daemon pays this at
//! each hand-over of a hit between threads (socket task, engine, WebSocket task)
//! when the next thread's core sat idle.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use beamfix::loadtest::percentiles;

/// Gap classes, lower bounds in microseconds.
const CLASSES_US: [u64; 4] = [50, 200, 1_000, 5_000];

#[derive(Debug, Default, Clone, Copy)]
struct Gaps {
    count: [u64; CLASSES_US.len()],
    total: [Duration; CLASSES_US.len()],
    max: Duration,
}

fn probe(run: Duration) -> Gaps {
    let mut gaps = Gaps::default();
    let start = Instant::now();
    let mut last = start;
    loop {
        let now = Instant::now();
        let gap = now - last;
        last = now;
        if now - start > run {
            return gaps;
        }
        gaps.max = gaps.max.max(gap);
        let us = u64::try_from(gap.as_micros()).unwrap_or(u64::MAX);
        if let Some(class) = CLASSES_US.iter().rposition(|&lo| us >= lo) {
            gaps.count[class] += 1;
            gaps.total[class] += gap;
        }
    }
}

/// Wake-up latencies of a parked thread, microseconds, sorted.
fn wake_latencies_us(gap: Duration, rounds: usize) -> Vec<f64> {
    let epoch = Instant::now();
    let now_ns = move || u64::try_from(epoch.elapsed().as_nanos()).unwrap_or(u64::MAX);
    // The send instant of the current wake-up, and the last one the sleeper
    // noted: the sender starts the next gap only once the two agree, so a slow
    // wake is never overtaken by the next.
    let sent_ns = Arc::new(AtomicU64::new(0));
    let noted_ns = Arc::new(AtomicU64::new(0));
    let done = Arc::new(AtomicBool::new(false));
    let sleeper = {
        let (sent_ns, noted_ns, done) = (sent_ns.clone(), noted_ns.clone(), done.clone());
        std::thread::spawn(move || {
            let mut out = Vec::with_capacity(rounds);
            while !done.load(Ordering::Acquire) {
                std::thread::park();
                let sent = sent_ns.load(Ordering::Acquire);
                if sent != noted_ns.load(Ordering::Relaxed) {
                    out.push(now_ns().saturating_sub(sent) as f64 / 1e3);
                    noted_ns.store(sent, Ordering::Release);
                }
            }
            out
        })
    };
    for _ in 0..rounds {
        while noted_ns.load(Ordering::Acquire) != sent_ns.load(Ordering::Relaxed) {
            std::hint::spin_loop();
        }
        let due = Instant::now() + gap;
        while Instant::now() < due {
            std::hint::spin_loop();
        }
        sent_ns.store(now_ns().max(1), Ordering::Release);
        sleeper.thread().unpark();
    }
    done.store(true, Ordering::Release);
    sleeper.thread().unpark();
    let mut out = sleeper.join().unwrap_or_default();
    out.sort_by(f64::total_cmp);
    out
}

fn main() {
    let mut args = std::env::args().skip(1);
    let first = args.next();
    if first.as_deref() == Some("wake") {
        let gap_us: u64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(200);
        let l = wake_latencies_us(Duration::from_micros(gap_us), 20_000);
        println!(
            "vcpu_gaps wake: {} wake-ups after {gap_us} us idle (us): {}",
            l.len(),
            percentiles(&l, 1)
        );
        return;
    }
    let seconds: f64 = first.and_then(|a| a.parse().ok()).unwrap_or(10.0);
    let run = Duration::from_secs_f64(seconds);
    let cores = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
    let threads: Vec<_> = (0..cores)
        .map(|_| std::thread::spawn(move || probe(run)))
        .collect();
    println!("vcpu_gaps: {cores} threads spinning for {seconds} s");
    for (i, t) in threads.into_iter().enumerate() {
        let Ok(g) = t.join() else {
            eprintln!("thread {i} panicked");
            continue;
        };
        let mut line = format!("thread {i}:");
        for (k, lo) in CLASSES_US.iter().enumerate() {
            let hi = CLASSES_US
                .get(k + 1)
                .map_or_else(|| "up".to_owned(), |h| format!("{h}"));
            line += &format!(
                "  {lo}-{hi} us: {} ({:.2} % of the time)",
                g.count[k],
                100.0 * g.total[k].as_secs_f64() / seconds
            );
        }
        line += &format!("  longest {:.2} ms", g.max.as_secs_f64() * 1e3);
        println!("{line}");
    }
}
