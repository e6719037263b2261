//! `beamfix simulate` and `beamfix locate` end to end, through the binary.

use std::io::Write;
use std::process::{Command, Stdio};

use serde_json::Value;

fn beamfix() -> Command {
    Command::new(env!("CARGO_BIN_EXE_beamfix"))
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("beamfix-test-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// Simulated Rhine hits and truth (the embedded default scenario, 120 s).
fn simulate(dir: &std::path::Path) -> (String, Vec<Value>) {
    let hits = dir.join("hits.ndjson");
    let truth = dir.join("truth.ndjson");
    let status = beamfix()
        .args(["simulate", "--duration-s", "120", "--output"])
        .arg(&hits)
        .arg("--truth")
        .arg(&truth)
        .status()
        .expect("runs");
    assert!(status.success());
    let truth = std::fs::read_to_string(truth)
        .expect("truth")
        .lines()
        .map(|l| serde_json::from_str(l).expect("truth json"))
        .collect();
    (std::fs::read_to_string(hits).expect("hits"), truth)
}

fn locate(input: &str, method: &str) -> (Vec<Value>, String) {
    let mut child = beamfix()
        .args(["locate", "--method", method])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawns");
    let mut stdin = child.stdin.take().expect("stdin");
    let input = input.to_owned();
    let writer = std::thread::spawn(move || stdin.write_all(input.as_bytes()));
    let out = child.wait_with_output().expect("runs");
    writer.join().expect("writer").expect("written");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let records = String::from_utf8(out.stdout)
        .expect("utf8")
        .lines()
        .map(|l| serde_json::from_str(l).expect("fix json"))
        .collect();
    (records, String::from_utf8_lossy(&out.stderr).into_owned())
}

/// The truth position (UTM) of `emitter` nearest in time to `t_ns`, linearly
/// interpolated between beam-pointing instants.
fn truth_at(truth: &[Value], emitter: &str, t_ns: i64) -> Option<(f64, f64)> {
    let rows: Vec<&Value> = truth.iter().filter(|t| t["emitter"] == emitter).collect();
    let i = rows.partition_point(|t| t["t_ns"].as_i64().unwrap_or(0) < t_ns);
    let (a, b) = (rows.get(i.checked_sub(1)?)?, rows.get(i)?);
    let (ta, tb) = (a["t_ns"].as_i64()? as f64, b["t_ns"].as_i64()? as f64);
    let w = (t_ns as f64 - ta) / (tb - ta);
    let lerp =
        |k: &str| a[k].as_f64().unwrap_or(0.0) * (1.0 - w) + b[k].as_f64().unwrap_or(0.0) * w;
    Some((lerp("easting_m"), lerp("northing_m")))
}

#[test]
fn located_fixes_of_the_simulated_rhine_lie_within_their_ellipses() {
    let dir = temp_dir("accuracy");
    let (hits, truth) = simulate(&dir);
    let (records, _) = locate(&hits, "wls");
    let fixes: Vec<&Value> = records.iter().filter(|r| r["type"] == "fix").collect();
    assert!(fixes.len() > 500, "{} fixes", fixes.len());
    let mut errors = Vec::new();
    let mut inside = 0;
    for f in &fixes {
        let emitter = f["emitter"].as_str().expect("emitter");
        let Some((e, n)) = truth_at(&truth, emitter, f["t_ns"].as_i64().expect("t_ns")) else {
            continue;
        };
        let de = f["easting_m"].as_f64().expect("e") - e;
        let dn = f["northing_m"].as_f64().expect("n") - n;
        let err = de.hypot(dn);
        errors.push(err);
        if err <= f["ellipse95"]["semi_major_m"].as_f64().expect("ellipse") {
            inside += 1;
        }
        assert!(f["lat"]
            .as_f64()
            .is_some_and(|lat| (49.0..49.5).contains(&lat)));
    }
    errors.sort_by(f64::total_cmp);
    let median = errors[errors.len() / 2];
    // The bound here is a few decimetres; a median under 0.5 m and most truths
    // inside the ellipse's major-axis circle fail loudly on any real regression.
    assert!(median < 0.5, "median error {median} m");
    assert!(
        inside as f64 > 0.9 * errors.len() as f64,
        "{inside} of {}",
        errors.len()
    );
}

#[test]
fn malformed_lines_are_reported_with_their_line_number_and_the_rest_still_located() {
    let dir = temp_dir("malformed");
    let (hits, _) = simulate(&dir);
    let (clean, _) = locate(&hits, "wls");
    let mut lines: Vec<String> = hits.lines().map(str::to_owned).collect();
    lines.insert(10, "this is not json".into());
    // A hit repeated: the grouper, not the decoder, rejects it.
    let repeated = lines[14].clone();
    lines.insert(15, repeated);
    lines.insert(20, r#"{"sensor":"NOPE","emitter":"E-1","t_ns":1}"#.into());
    lines.insert(
        30,
        r#"{"sensor":"R1","emitter":"E-1","t_ns":"soon"}"#.into(),
    );
    let (records, stderr) = locate(&(lines.join("\n") + "\n"), "wls");
    assert!(stderr.contains("line 11:"), "{stderr}");
    assert!(stderr.contains("line 16: duplicate"), "{stderr}");
    assert!(stderr.contains("line 21: unknown sensor"), "{stderr}");
    assert!(stderr.contains("line 31:"), "{stderr}");
    // Reported in input order, whichever stage rejected the line.
    let reported: Vec<u64> = stderr
        .lines()
        .filter_map(|l| l.strip_prefix("line ")?.split(':').next()?.parse().ok())
        .collect();
    assert_eq!(reported, [11, 16, 21, 31], "{stderr}");
    let count = |r: &[Value]| r.iter().filter(|x| x["type"] == "fix").count();
    assert_eq!(count(&records), count(&clean));
}

#[test]
fn the_paper_method_locates_the_same_stream() {
    let dir = temp_dir("paper");
    let (hits, _) = simulate(&dir);
    let (records, _) = locate(&hits, "paper");
    let fixes: Vec<&Value> = records.iter().filter(|r| r["type"] == "fix").collect();
    assert!(fixes.len() > 500);
    assert!(fixes
        .iter()
        .all(|f| f["method"] == "paper" && f["motion"] == "snapshot"));
}
