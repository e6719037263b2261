//! The shared vocabulary of the core: sensors, emitters, hits and the indices that
//! tie them together. No logic beyond construction, no serialisation.

use std::fmt;
use std::sync::Arc;

/// The hash map of the per-hit path (emitter and sensor ids to their state):
/// foldhash, seeded per process, instead of the standard library's SipHash,
/// which cost 1.6 % more of `locate`'s instructions over the four lookups a
/// hit makes (docs/dependencies.md). Iteration order is as arbitrary as with
/// the standard hasher, and nothing written out depends on it.
pub type FastMap<K, V> = std::collections::HashMap<K, V, foldhash::fast::RandomState>;

/// The hash set of the per-hit path, with [`FastMap`]'s hasher.
pub type FastSet<K> = std::collections::HashSet<K, foldhash::fast::RandomState>;

/// Index of a sensor in the network's [`crate::config::Network`]; cheap to copy and
/// compare, so the hot path never touches sensor id strings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct SensorIndex(pub u16);

impl SensorIndex {
    /// The index as a `usize`, for slice indexing.
    #[must_use]
    pub fn get(self) -> usize {
        usize::from(self.0)
    }
}

/// Whether `sensor` is seen here for the first time, and marks it seen: `seen`
/// holds a network's first 64 sensors as bits (sensor indices are small, a
/// network's order in its config); beyond them `seen_before` searches the
/// caller's earlier ones.
pub fn first_sighting(
    seen: &mut u64,
    sensor: SensorIndex,
    seen_before: impl FnOnce() -> bool,
) -> bool {
    match 1_u64.checked_shl(u32::from(sensor.0)) {
        Some(bit) => {
            let fresh = *seen & bit == 0;
            *seen |= bit;
            fresh
        }
        None => !seen_before(),
    }
}

/// A radar transmitter's identity as the MRDs characterise it (for example
/// `E-244690000`). Interned: clones share one allocation.
#[derive(Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct EmitterId(Arc<str>);

impl EmitterId {
    /// Wraps an id string.
    #[must_use]
    pub fn new(id: &str) -> Self {
        Self(Arc::from(id))
    }

    /// The id as text.
    #[must_use]
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// Whether another clone of this id exists. (False is final: with no other
    /// clone, nobody else can make one.)
    #[must_use]
    pub fn is_held_elsewhere(&self) -> bool {
        Arc::strong_count(&self.0) > 1
    }
}

/// An id is looked up by its text (the wire decoder's interning set): it hashes
/// and compares as its `str`, as `Arc<str>` does.
impl std::borrow::Borrow<str> for EmitterId {
    fn borrow(&self) -> &str {
        &self.0
    }
}

impl fmt::Debug for EmitterId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:?}", &*self.0)
    }
}

impl fmt::Display for EmitterId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// One beam hit: sensor `sensor` saw the beam of `emitter` peak at `t_ns`
/// (nanoseconds since the Unix epoch, UTC, on the sensor's clock).
#[derive(Debug, Clone, PartialEq)]
pub struct Hit {
    pub sensor: SensorIndex,
    pub emitter: EmitterId,
    pub t_ns: i64,
    /// Per-sensor message counter, when the sensor sends one.
    pub seq: Option<u64>,
    /// Received signal strength, when the sensor reports it.
    pub rssi_dbm: Option<f32>,
}

/// Nanoseconds per second, for the one conversion between the integer wire time and
/// the floating-point seconds the solver works in.
pub const NS_PER_S: f64 = 1e9;
