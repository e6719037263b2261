//! The deployment files agree with the code: the Kubernetes ConfigMap holds a
//! valid config with the shipped sensors, the probes use routes the daemon
//! serves, and every metric the alerts and the Grafana dashboard query exists.
//! (Their syntax is checked by promtool and kubernetes-validate in `.ci/run`.)

use std::collections::BTreeSet;

use beamfix::config::Config;

fn read(path: &str) -> String {
    let full = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(path);
    std::fs::read_to_string(&full).unwrap_or_else(|e| panic!("{}: {e}", full.display()))
}

/// The block scalar under `key: |` in a YAML file, de-indented.
fn block_scalar(yaml: &str, key: &str) -> String {
    let mut lines = yaml.lines().skip_while(|l| l.trim() != format!("{key}: |"));
    let header = lines.next().expect("the key");
    let key_indent = header.len() - header.trim_start().len();
    let body: Vec<&str> = lines
        .take_while(|l| l.trim().is_empty() || l.len() - l.trim_start().len() > key_indent)
        .collect();
    let indent = body
        .iter()
        .filter(|l| !l.trim().is_empty())
        .map(|l| l.len() - l.trim_start().len())
        .min()
        .unwrap_or(0);
    body.iter()
        .map(|l| l.get(indent..).unwrap_or(""))
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn the_configmap_holds_a_valid_config_with_the_shipped_sensors() {
    let text = block_scalar(&read("deploy/kubernetes/configmap.yaml"), "beamfix.toml");
    let deployed = Config::from_toml(&text).expect("the ConfigMap's beamfix.toml is valid");
    let shipped = Config::from_toml(&read("config/beamfix.toml")).expect("shipped config");
    assert_eq!(deployed.network.ids, shipped.network.ids);
    assert_eq!(deployed.network.lat_lon_deg, shipped.network.lat_lon_deg);
}

#[test]
fn the_probes_use_routes_the_daemon_serves() {
    let deployment = read("deploy/kubernetes/deployment.yaml");
    for path in ["/healthz", "/readyz"] {
        assert!(deployment.contains(&format!("path: {path}")), "{path}");
        assert!(beamfix::publish::ROUTES.contains(&("get", path)), "{path}");
    }
    assert!(read("Dockerfile").contains("GET /healthz"));
}

/// `beamfix_*` names in a text, with histogram series suffixes removed.
fn metric_names(text: &str) -> BTreeSet<String> {
    let mut names = BTreeSet::new();
    let mut rest = text;
    while let Some(i) = rest.find("beamfix_") {
        let tail = &rest[i..];
        let end = tail
            .find(|c: char| !(c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_'))
            .unwrap_or(tail.len());
        let name = &tail[..end];
        let base = ["_bucket", "_sum", "_count"]
            .iter()
            .find_map(|s| name.strip_suffix(s))
            .unwrap_or(name);
        names.insert(base.to_owned());
        rest = &tail[end..];
    }
    names
}

#[test]
fn every_metric_the_alerts_and_grafana_query_is_declared_and_documented() {
    let declared = read("src/metrics.rs");
    let documented = read("docs/api.md");
    let mut queried = BTreeSet::new();
    for file in [
        "deploy/prometheus/alerts.yml",
        "deploy/prometheus/alerts.test.yml",
        "deploy/grafana/dashboards/beamfix.json",
    ] {
        let names = metric_names(&read(file));
        assert!(names.len() >= 5, "{file}: {names:?}");
        queried.extend(names);
    }
    for name in &queried {
        let bare = name.strip_prefix("beamfix_").expect("prefix");
        assert!(
            declared.contains(&format!("\"{bare}\"")),
            "{name} is queried but not declared in src/metrics.rs"
        );
        assert!(
            documented.contains(&format!("`{name}`")),
            "{name} is queried but not listed in docs/api.md"
        );
    }
}
