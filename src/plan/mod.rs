//! Network planning (the seed paper's second half, corrected): coverage maps of
//! the predicted error ([`grid`]), singular geometry ([`topology`]), the
//! expenditure model ([`cost`]), the cheapest sensor set that keeps the error
//! under a threshold ([`optimize`]), the pictures ([`plot`]) and the map's CSV and
//! GeoJSON ([`export`]).
//!
//! Pure and synchronous: no I/O, no clock (pictures are PNG bytes). The commands
//! that read and write files are in [`cli`]. Frame: the network's local plane
//! metres; the UTM zone of the network for axes and exports.

pub mod cli;
pub mod cost;
pub mod export;
pub mod grid;
pub mod optimize;
pub mod plot;
pub mod settings;
pub mod topology;

/// Why a planning question has no answer. Every variant is a normal outcome,
/// reported to the user with the numbers that explain it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error("too few sensors: a position needs {needed}, the set has {got}")]
    TooFewSensors { needed: usize, got: usize },
    #[error(
        "the threshold {threshold_m} m is unreachable: with every sensor on, {achieved_share:.1} % \
         of the demand meets it (best error {best_m:.3} m), {required_share:.1} % is required"
    )]
    Unreachable {
        threshold_m: f64,
        best_m: f64,
        achieved_share: f64,
        required_share: f64,
    },
    #[error("at most {max} candidate sites can be optimised, got {got}")]
    TooManySites { max: usize, got: usize },
    #[error("{what} must be {requirement}, got {value}")]
    BadInput {
        what: &'static str,
        requirement: &'static str,
        value: f64,
    },
    #[error("the planning region is empty")]
    EmptyRegion,
    #[error("no demand: no position or cell to plan for")]
    NoDemand,
    #[error("the lower-bound linear program failed: {0}")]
    LowerBound(String),
    #[error("picture: {0}")]
    Picture(String),
}
