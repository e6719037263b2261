//! What one WebSocket client asked to see (pure): some emitters, a bounding box,
//! or everything; parsed from query parameters or a `subscribe` message.

use std::collections::HashSet;

use serde::Deserialize;

/// A geographic box, degrees, in GeoJSON order `[min_lon, min_lat, max_lon,
/// max_lat]`. A box with `min_lon > max_lon` crosses the antimeridian.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BBox {
    pub min_lon_deg: f64,
    pub min_lat_deg: f64,
    pub max_lon_deg: f64,
    pub max_lat_deg: f64,
}

impl BBox {
    pub fn new(v: [f64; 4]) -> Result<Self, FilterError> {
        let [min_lon_deg, min_lat_deg, max_lon_deg, max_lat_deg] = v;
        let lon_ok = |x: f64| (-180.0..=180.0).contains(&x);
        let lat_ok = |x: f64| (-90.0..=90.0).contains(&x);
        let in_range = lon_ok(min_lon_deg)
            && lon_ok(max_lon_deg)
            && lat_ok(min_lat_deg)
            && lat_ok(max_lat_deg);
        if !in_range || min_lat_deg > max_lat_deg {
            return Err(FilterError::BadBBox);
        }
        Ok(Self {
            min_lon_deg,
            min_lat_deg,
            max_lon_deg,
            max_lat_deg,
        })
    }

    #[must_use]
    pub fn contains(&self, lat_deg: f64, lon_deg: f64) -> bool {
        let lat_in = (self.min_lat_deg..=self.max_lat_deg).contains(&lat_deg);
        let lon_in = if self.min_lon_deg <= self.max_lon_deg {
            (self.min_lon_deg..=self.max_lon_deg).contains(&lon_deg)
        } else {
            lon_deg >= self.min_lon_deg || lon_deg <= self.max_lon_deg
        };
        lat_in && lon_in
    }
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FilterError {
    #[error("bbox must be min_lon,min_lat,max_lon,max_lat in degrees")]
    BadBBox,
    #[error("emitters must be a comma-separated list of at most {max} ids")]
    TooManyEmitters { max: usize },
    #[error("subscribe message: {0}")]
    BadMessage(String),
}

/// Emitters one client may name, at most.
pub const MAX_SUBSCRIBED_EMITTERS: usize = 1024;

/// A client's filter. Both parts must match when both are set.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Filter {
    pub emitters: Option<HashSet<String>>,
    pub bbox: Option<BBox>,
}

/// The `subscribe` message a client may send at any time; it replaces the filter.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SubscribeMessage {
    #[serde(rename = "type")]
    kind: String,
    #[serde(default)]
    emitters: Option<Vec<String>>,
    #[serde(default)]
    bbox: Option<[f64; 4]>,
}

impl Filter {
    /// From the query parameters `emitters=E-1,E-2` and `bbox=8.38,49.21,8.39,49.23`.
    pub fn from_query(emitters: Option<&str>, bbox: Option<&str>) -> Result<Self, FilterError> {
        let emitters = match emitters {
            None => None,
            Some(list) => Some(emitter_set(
                list.split(',').map(str::trim).filter(|s| !s.is_empty()),
            )?),
        };
        let bbox = match bbox {
            None => None,
            Some(text) => {
                let parts: Vec<f64> = text
                    .split(',')
                    .map(|p| p.trim().parse::<f64>())
                    .collect::<Result<_, _>>()
                    .map_err(|_| FilterError::BadBBox)?;
                let arr: [f64; 4] = parts.try_into().map_err(|_| FilterError::BadBBox)?;
                Some(BBox::new(arr)?)
            }
        };
        Ok(Self { emitters, bbox })
    }

    /// From a client's text message `{"type":"subscribe","emitters":[..],"bbox":[..]}`.
    pub fn from_message(text: &str) -> Result<Self, FilterError> {
        let msg: SubscribeMessage =
            serde_json::from_str(text).map_err(|e| FilterError::BadMessage(e.to_string()))?;
        if msg.kind != "subscribe" {
            return Err(FilterError::BadMessage(format!(
                "unknown message type {:?}",
                msg.kind
            )));
        }
        let emitters = match msg.emitters {
            None => None,
            Some(list) => Some(emitter_set(list.iter().map(String::as_str))?),
        };
        let bbox = msg.bbox.map(BBox::new).transpose()?;
        Ok(Self { emitters, bbox })
    }

    /// Whether the emitter part of the filter passes `emitter` (for messages
    /// without a position, such as tombstones).
    #[must_use]
    pub fn matches_emitter(&self, emitter: &str) -> bool {
        self.emitters
            .as_ref()
            .is_none_or(|set| set.contains(emitter))
    }

    /// Whether a message about `emitter`, last known at `position` (lat, lon
    /// degrees), is for this client. With a box, a vessel of unknown position is
    /// not.
    #[must_use]
    pub fn matches(&self, emitter: &str, position: Option<(f64, f64)>) -> bool {
        if let Some(set) = &self.emitters {
            if !set.contains(emitter) {
                return false;
            }
        }
        match (&self.bbox, position) {
            (None, _) => true,
            (Some(b), Some((lat, lon))) => b.contains(lat, lon),
            (Some(_), None) => false,
        }
    }
}

fn emitter_set<'a>(ids: impl Iterator<Item = &'a str>) -> Result<HashSet<String>, FilterError> {
    let set: HashSet<String> = ids.map(str::to_owned).collect();
    if set.len() > MAX_SUBSCRIBED_EMITTERS {
        return Err(FilterError::TooManyEmitters {
            max: MAX_SUBSCRIBED_EMITTERS,
        });
    }
    Ok(set)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_empty_filter_matches_everything() {
        let f = Filter::default();
        assert!(f.matches("E-1", None));
        assert!(f.matches("E-1", Some((0.0, 0.0))));
    }

    #[test]
    fn an_emitter_filter_passes_only_named_emitters() {
        let f = Filter::from_query(Some("E-1, E-2"), None).expect("valid");
        assert!(f.matches("E-2", None));
        assert!(!f.matches("E-3", None));
    }

    #[test]
    fn a_bbox_filter_passes_positions_inside_and_not_unknown_ones() {
        let f = Filter::from_query(None, Some("8.38,49.21,8.39,49.23")).expect("valid");
        assert!(f.matches("E", Some((49.22, 8.385))));
        assert!(!f.matches("E", Some((49.24, 8.385))));
        assert!(!f.matches("E", None));
    }

    #[test]
    fn a_bbox_across_the_antimeridian_wraps() {
        let b = BBox::new([170.0, -10.0, -170.0, 10.0]).expect("valid");
        assert!(b.contains(0.0, 175.0));
        assert!(b.contains(0.0, -175.0));
        assert!(!b.contains(0.0, 0.0));
    }

    #[test]
    fn malformed_filters_are_rejected() {
        assert_eq!(
            Filter::from_query(None, Some("1,2,3")),
            Err(FilterError::BadBBox)
        );
        assert_eq!(
            Filter::from_query(None, Some("0,50,1,40")),
            Err(FilterError::BadBBox)
        );
        assert!(Filter::from_message(r#"{"type":"hello"}"#).is_err());
        assert!(Filter::from_message("not json").is_err());
    }

    #[test]
    fn a_subscribe_message_sets_both_parts() {
        let f = Filter::from_message(
            r#"{"type":"subscribe","emitters":["E-1"],"bbox":[8.0,49.0,9.0,50.0]}"#,
        )
        .expect("valid");
        assert!(f.matches("E-1", Some((49.5, 8.5))));
        assert!(!f.matches("E-1", Some((48.5, 8.5))));
        assert!(!f.matches("E-2", Some((49.5, 8.5))));
    }
}
