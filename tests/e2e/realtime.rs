//! `server.realtime_priority`: the daemon binary's threads under `SCHED_RR`, and
//! a refusal at start that says why when it may not have them.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use beamfix::sched::Policy;

use crate::helpers::{KillOnDrop, DEADLINE};

/// The priority the test asks for: low, so that it never competes with
/// anything that matters on the machine.
const PRIORITY: u8 = 3;

/// Each thread of `pid`: its name, its policy (0 `SCHED_OTHER`, 2 `SCHED_RR`)
/// and its real-time priority, from `/proc/PID/task/TID/stat` (fields 40 and
/// 41, counted after the parenthesised name).
fn threads(pid: u32) -> Vec<(String, u32, u32)> {
    let mut out = Vec::new();
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return out;
    };
    for task in tasks.flatten() {
        let path = task.path();
        let (Ok(name), Ok(stat)) = (
            std::fs::read_to_string(path.join("comm")),
            std::fs::read_to_string(path.join("stat")),
        ) else {
            continue;
        };
        let Some((_, after_name)) = stat.rsplit_once(')') else {
            continue;
        };
        // after_name starts at field 3 (state): field n is index n - 3.
        let fields: Vec<&str> = after_name.split_whitespace().collect();
        let field = |n: usize| fields.get(n - 3).and_then(|f| f.parse().ok()).unwrap_or(0);
        out.push((name.trim().to_owned(), field(41), field(40)));
    }
    out
}

/// `beamfix serve` on loopback at [`PRIORITY`], as `command` runs it.
fn serve(mut command: Command) -> std::process::Child {
    command
        .args(["--log-json", "serve"])
        .args(["--udp", "127.0.0.1:0", "--tcp", "127.0.0.1:0"])
        .args(["--http", "127.0.0.1:0", "--metrics", "127.0.0.1:0"])
        .env("BEAMFIX_SERVER__REALTIME_PRIORITY", PRIORITY.to_string())
        .env("BEAMFIX_SERVER__ENGINE_SHARDS", "2")
        .env("BEAMFIX_LOG", "info")
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .expect("spawn beamfix")
}

/// Waits for a daemon that must not start: it exits with an error, and its
/// log names the setting and the policy.
fn assert_refused(child: std::process::Child) {
    let mut child = KillOnDrop(child);
    let deadline = Instant::now() + DEADLINE;
    let status = loop {
        if let Some(status) = child.0.try_wait().expect("wait") {
            break status;
        }
        assert!(
            Instant::now() < deadline,
            "the daemon started without its priority"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let stderr = child.0.stderr.take().expect("stderr");
    let log: Vec<String> = BufReader::new(stderr)
        .lines()
        .map_while(Result::ok)
        .collect();
    assert!(
        !status.success(),
        "exited well without its priority: {log:?}"
    );
    let text = log.join("\n");
    assert!(text.contains("server.realtime_priority"), "{text}");
    assert!(text.contains("the kernel refused SCHED_RR 3"), "{text}");
}

fn is_root() -> bool {
    std::fs::read_to_string("/proc/self/status").is_ok_and(|s| {
        s.lines()
            .find(|l| l.starts_with("Uid:"))
            .is_some_and(|l| l.split_whitespace().nth(1) == Some("0"))
    })
}

#[cfg(target_os = "linux")]
#[test]
fn a_daemon_that_may_not_have_its_realtime_priority_refuses_to_start_and_says_why() {
    if !is_root() {
        // Not root: whether this user may depends on RLIMIT_RTPRIO.
        if Policy::RoundRobin(PRIORITY).check().is_err() {
            assert_refused(serve(Command::new(env!("CARGO_BIN_EXE_beamfix"))));
        } else {
            eprintln!("this user may use SCHED_RR {PRIORITY}; nothing to refuse");
        }
        return;
    }
    // Root may: run the daemon as nobody, without the capability (util-linux's
    // setpriv, on every Debian machine).
    let mut command = Command::new("setpriv");
    command
        .args(["--reuid=65534", "--regid=65534", "--clear-groups", "--"])
        .arg(env!("CARGO_BIN_EXE_beamfix"));
    assert_refused(serve(command));
}

#[cfg(target_os = "linux")]
#[test]
fn a_daemon_at_a_realtime_priority_runs_its_engines_and_workers_under_it() {
    if Policy::RoundRobin(PRIORITY).check().is_err() {
        eprintln!("SCHED_RR {PRIORITY} not permitted here; the refusal is the other test's");
        return;
    }
    let mut child = serve(Command::new(env!("CARGO_BIN_EXE_beamfix")));
    let stderr = child.stderr.take().expect("stderr");
    let pid = child.id();
    let child = KillOnDrop(child);
    let mut lines = BufReader::new(stderr).lines();

    let deadline = Instant::now() + DEADLINE;
    loop {
        assert!(Instant::now() < deadline, "no listening line");
        let line = lines.next().expect("a log line").expect("read log");
        if line.contains("\"listening\"") {
            assert!(line.contains("SCHED_RR 3"), "{line}");
            break;
        }
    }
    std::thread::spawn(move || for _ in lines {});

    // The workers set their policy the first time they idle: soon after start.
    let (mut engines, mut workers_rr, mut main) = (0, 0, None);
    while Instant::now() < deadline {
        let all = threads(pid);
        let rr = |name: &str| {
            all.iter()
                .filter(|(n, policy, prio)| n.starts_with(name) && *policy == 2 && *prio == 3)
                .count()
        };
        engines = rr("engine-");
        workers_rr = rr("tokio-rt");
        main = all
            .iter()
            .find(|(n, _, _)| n == "beamfix")
            .map(|(_, policy, _)| *policy);
        if engines == 2 && workers_rr >= 1 {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    assert_eq!(engines, 2, "both engine threads under SCHED_RR 3");
    assert!(workers_rr >= 1, "the runtime's workers under SCHED_RR 3");
    assert_eq!(main, Some(0), "the main thread keeps the ordinary policy");
    drop(child);
}
