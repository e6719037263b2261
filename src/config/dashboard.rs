//! `[dashboard]`: the operator page the daemon serves at `/` (optional table).

use std::path::PathBuf;

use serde::Deserialize;

use super::ConfigError;

/// `[dashboard]` as written; every key is optional.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawDashboard {
    pub overlay_geojson_path: Option<PathBuf>,
}

/// The dashboard's settings, validated.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct DashboardConfig {
    /// A GeoJSON file (WGS84 lon/lat, RFC 7946) of coastline, fairway or other
    /// reference lines the page draws under the traffic. It is read when the page
    /// asks for it (`GET /api/v1/overlay.json`), so it can be replaced while the
    /// daemon runs; a relative path is relative to the working directory.
    pub overlay_geojson_path: Option<PathBuf>,
}

impl DashboardConfig {
    pub fn validate(raw: &RawDashboard) -> Result<Self, ConfigError> {
        if raw
            .overlay_geojson_path
            .as_ref()
            .is_some_and(|p| p.as_os_str().is_empty())
        {
            return Err(ConfigError::Empty {
                key: "dashboard.overlay_geojson_path",
            });
        }
        Ok(Self {
            overlay_geojson_path: raw.overlay_geojson_path.clone(),
        })
    }
}

#[cfg(test)]
mod tests {
    use crate::config::{Config, EMBEDDED_DEFAULT};

    #[test]
    fn a_config_without_dashboard_table_has_no_overlay() {
        let c = Config::embedded_default().expect("default");
        assert_eq!(c.dashboard.overlay_geojson_path, None);
    }

    #[test]
    fn the_overlay_path_is_read_from_the_file_and_the_environment() {
        let text =
            format!("{EMBEDDED_DEFAULT}\n[dashboard]\noverlay_geojson_path = \"a.geojson\"\n");
        let c = Config::from_toml(&text).expect("valid");
        assert_eq!(
            c.dashboard.overlay_geojson_path.as_deref(),
            Some(std::path::Path::new("a.geojson"))
        );
        let vars = [(
            "BEAMFIX_DASHBOARD__OVERLAY_GEOJSON_PATH".to_owned(),
            "/srv/fairway.geojson".to_owned(),
        )];
        let c = Config::from_toml_with_env(&text, vars).expect("valid");
        assert_eq!(
            c.dashboard.overlay_geojson_path.as_deref(),
            Some(std::path::Path::new("/srv/fairway.geojson"))
        );
    }

    #[test]
    fn an_empty_overlay_path_and_an_unknown_key_are_errors() {
        let empty = format!("{EMBEDDED_DEFAULT}\n[dashboard]\noverlay_geojson_path = \"\"\n");
        let err = Config::from_toml(&empty).expect_err("empty path");
        assert!(err.to_string().contains("overlay_geojson_path"), "{err}");
        let typo = format!("{EMBEDDED_DEFAULT}\n[dashboard]\noverlay_path = \"x\"\n");
        let err = Config::from_toml(&typo).expect_err("unknown key");
        assert!(err.to_string().contains("overlay_path"), "{err}");
    }
}
