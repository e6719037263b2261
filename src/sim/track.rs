//! Vessel tracks in the local plane: straight legs between waypoints joined by arcs
//! flown at a constant turn rate, so position, heading and turn rate are exact
//! closed-form functions of time.

use std::f64::consts::TAU;

use nalgebra::{Rotation2, Vector2};

use crate::solver::geometry::bearing;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrackError {
    #[error("waypoints {index} and {next} coincide")]
    CoincidentWaypoints { index: usize, next: usize },
    #[error(
        "the turn at waypoint {index} needs {needed_m:.0} m of each leg at the configured turn rate, \
         but a leg is only {available_m:.0} m long (half of it may be used)"
    )]
    TurnTooTight {
        index: usize,
        needed_m: f64,
        available_m: f64,
    },
    #[error("a moving vessel needs a positive speed and turn rate")]
    BadKinematics,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Segment {
    Line {
        from: Vector2<f64>,
        dir: Vector2<f64>,
        length_m: f64,
    },
    Arc {
        centre: Vector2<f64>,
        /// From the centre to the arc's start.
        start_radius: Vector2<f64>,
        /// Direction of travel at the start.
        start_dir: Vector2<f64>,
        radius_m: f64,
        /// +1 for a left (counter-clockwise) turn, -1 for a right turn.
        turn: f64,
        length_m: f64,
    },
}

impl Segment {
    fn length_m(&self) -> f64 {
        match self {
            Self::Line { length_m, .. } | Self::Arc { length_m, .. } => *length_m,
        }
    }

    /// Position, unit direction of travel and heading rate (rad/s, clockwise
    /// positive) at arc length `u` along the segment, at `speed_mps`.
    fn at(&self, u: f64, speed_mps: f64) -> (Vector2<f64>, Vector2<f64>, f64) {
        match *self {
            Self::Line { from, dir, .. } => (from + dir * u, dir, 0.0),
            Self::Arc {
                centre,
                start_radius,
                start_dir,
                radius_m,
                turn,
                ..
            } => {
                let rot = Rotation2::new(turn * u / radius_m);
                (
                    centre + rot * start_radius,
                    rot * start_dir,
                    -turn * speed_mps / radius_m,
                )
            }
        }
    }
}

/// The kinematic state of a vessel at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VesselState {
    pub position_m: Vector2<f64>,
    pub velocity_mps: Vector2<f64>,
    /// Heading, clockwise from grid north, radians (the bow points along the track).
    pub heading_rad: f64,
    /// Rate of turn, rad/s, clockwise positive.
    pub turn_rate_rad_s: f64,
}

/// A vessel's path: a fixed point, or legs and arcs traversed at constant speed.
#[derive(Debug, Clone)]
pub struct Track {
    segments: Vec<Segment>,
    /// Cumulative length at each segment's start.
    starts_m: Vec<f64>,
    total_m: f64,
    speed_mps: f64,
    looped: bool,
    fixed: Option<(Vector2<f64>, f64)>,
}

impl Track {
    /// A vessel that holds still at `position_m` with the given heading.
    #[must_use]
    pub fn fixed(position_m: Vector2<f64>, heading_rad: f64) -> Self {
        Self {
            segments: Vec::new(),
            starts_m: Vec::new(),
            total_m: 0.0,
            speed_mps: 0.0,
            looped: false,
            fixed: Some((position_m, heading_rad)),
        }
    }

    /// A circle of radius `speed / turn_rate` flown for ever, starting at `start_m`
    /// heading `heading_rad`; `turn_rate_rad_s > 0` turns to starboard.
    pub fn circle(
        start_m: Vector2<f64>,
        heading_rad: f64,
        speed_mps: f64,
        turn_rate_rad_s: f64,
    ) -> Result<Self, TrackError> {
        if !(speed_mps > 0.0) || turn_rate_rad_s == 0.0 || !turn_rate_rad_s.is_finite() {
            return Err(TrackError::BadKinematics);
        }
        let radius_m = speed_mps / turn_rate_rad_s.abs();
        let dir = Vector2::new(heading_rad.sin(), heading_rad.cos());
        // Starboard (clockwise) turns are negative in the x-east, y-north frame.
        let turn = -turn_rate_rad_s.signum();
        let normal = turn * Vector2::new(-dir.y, dir.x);
        let centre = start_m + radius_m * normal;
        let seg = Segment::Arc {
            centre,
            start_radius: start_m - centre,
            start_dir: dir,
            radius_m,
            turn,
            length_m: TAU * radius_m,
        };
        Ok(Self {
            segments: vec![seg],
            starts_m: vec![0.0],
            total_m: TAU * radius_m,
            speed_mps,
            looped: true,
            fixed: None,
        })
    }

    /// Legs through `waypoints_m`, joined by arcs at `turn_rate_rad_s`; closed back
    /// to the first waypoint when `looped`. An open track ends at its last point.
    pub fn through(
        waypoints_m: &[Vector2<f64>],
        speed_mps: f64,
        turn_rate_rad_s: f64,
        looped: bool,
    ) -> Result<Self, TrackError> {
        if waypoints_m.len() == 1 {
            return Ok(Self::fixed(waypoints_m[0], 0.0));
        }
        if !(speed_mps > 0.0) || !(turn_rate_rad_s > 0.0) || !turn_rate_rad_s.is_finite() {
            return Err(TrackError::BadKinematics);
        }
        let n = waypoints_m.len();
        let legs = if looped { n } else { n - 1 };
        let mut dirs = Vec::with_capacity(legs);
        let mut lens = Vec::with_capacity(legs);
        for i in 0..legs {
            let d = waypoints_m[(i + 1) % n] - waypoints_m[i];
            let len = d.norm();
            if len <= 1e-9 {
                return Err(TrackError::CoincidentWaypoints {
                    index: i,
                    next: (i + 1) % n,
                });
            }
            dirs.push(d / len);
            lens.push(len);
        }
        let radius_m = speed_mps / turn_rate_rad_s;
        // Corner i is at the end of leg i - 1 and the start of leg i.
        let corners: Vec<usize> = if looped {
            (0..n).collect()
        } else {
            (1..n - 1).collect()
        };
        let mut tangent = vec![0.0; n];
        for &c in &corners {
            let d_in = dirs[(c + legs - 1) % legs];
            let d_out = dirs[c % legs];
            let angle = d_in.perp(&d_out).atan2(d_in.dot(&d_out));
            let t = radius_m * (angle.abs() / 2.0).tan();
            let available = lens[(c + legs - 1) % legs].min(lens[c % legs]) / 2.0;
            if t > available {
                return Err(TrackError::TurnTooTight {
                    index: c,
                    needed_m: t,
                    available_m: 2.0 * available,
                });
            }
            tangent[c] = t;
        }
        let mut segments = Vec::new();
        for i in 0..legs {
            let from = waypoints_m[i] + dirs[i] * tangent[i];
            let end_corner = (i + 1) % n;
            let line_len = lens[i] - tangent[i] - tangent[end_corner];
            if line_len > 0.0 {
                segments.push(Segment::Line {
                    from,
                    dir: dirs[i],
                    length_m: line_len,
                });
            }
            if tangent[end_corner] > 0.0 {
                let d_in = dirs[i];
                let d_out = dirs[(i + 1) % legs];
                let angle = d_in.perp(&d_out).atan2(d_in.dot(&d_out));
                let turn = angle.signum();
                let start = waypoints_m[end_corner] - d_in * tangent[end_corner];
                let centre = start + radius_m * turn * Vector2::new(-d_in.y, d_in.x);
                segments.push(Segment::Arc {
                    centre,
                    start_radius: start - centre,
                    start_dir: d_in,
                    radius_m,
                    turn,
                    length_m: radius_m * angle.abs(),
                });
            }
        }
        let mut starts_m = Vec::with_capacity(segments.len());
        let mut total_m = 0.0;
        for s in &segments {
            starts_m.push(total_m);
            total_m += s.length_m();
        }
        Ok(Self {
            segments,
            starts_m,
            total_m,
            speed_mps,
            looped,
            fixed: None,
        })
    }

    /// Speed along the track, m/s (zero for a fixed point).
    #[must_use]
    pub fn speed_mps(&self) -> f64 {
        self.speed_mps
    }

    /// Length of one pass, metres.
    #[must_use]
    pub fn length_m(&self) -> f64 {
        self.total_m
    }

    /// The state `t_s` seconds after the vessel left the track's start.
    #[must_use]
    pub fn state(&self, t_s: f64) -> VesselState {
        if let Some((p, h)) = self.fixed {
            return VesselState {
                position_m: p,
                velocity_mps: Vector2::zeros(),
                heading_rad: h,
                turn_rate_rad_s: 0.0,
            };
        }
        let mut s = self.speed_mps * t_s;
        let mut speed = self.speed_mps;
        if self.looped {
            s = s.rem_euclid(self.total_m);
        } else if s >= self.total_m {
            s = self.total_m;
            speed = 0.0;
        } else if s < 0.0 {
            s = 0.0;
            speed = 0.0;
        }
        let i = self
            .starts_m
            .partition_point(|&start| start <= s)
            .saturating_sub(1);
        let seg = &self.segments[i];
        let u = (s - self.starts_m[i]).min(seg.length_m());
        let (p, dir, turn_rate) = seg.at(u, self.speed_mps);
        VesselState {
            position_m: p,
            velocity_mps: dir * speed,
            heading_rad: bearing(Vector2::zeros(), dir),
            turn_rate_rad_s: if speed > 0.0 { turn_rate } else { 0.0 },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;
    use std::f64::consts::FRAC_PI_4;

    #[test]
    fn a_square_loop_is_continuous_and_turns_at_the_configured_rate() {
        let pts = [
            Vector2::new(0.0, 0.0),
            Vector2::new(0.0, 1000.0),
            Vector2::new(1000.0, 1000.0),
            Vector2::new(1000.0, 0.0),
        ];
        let rate = 3f64.to_radians();
        let track = Track::through(&pts, 5.0, rate, true).expect("track");
        let mut prev = track.state(0.0);
        let dt = 0.01;
        let mut max_rate: f64 = 0.0;
        for k in 1..(track.length_m() / 5.0 / dt) as usize {
            let s = track.state(k as f64 * dt);
            assert!((s.position_m - prev.position_m).norm() <= 5.0 * dt + 1e-9);
            max_rate = max_rate.max(s.turn_rate_rad_s.abs());
            prev = s;
        }
        assert_abs_diff_eq!(max_rate, rate, epsilon = 1e-12);
        // Clockwise square: the turns are to starboard. The track starts where the
        // first corner's arc ends; the next arc is mid-way after a straight leg.
        let radius = 5.0 / rate;
        let mid_turn = track.state((1000.0 - 2.0 * radius + radius * FRAC_PI_4) / 5.0);
        assert!(mid_turn.turn_rate_rad_s > 0.0);
    }

    #[test]
    fn a_circle_returns_to_its_start_after_one_turn() {
        let rate = 3f64.to_radians();
        let c = Track::circle(Vector2::new(10.0, 20.0), 0.3, 5.0, rate).expect("circle");
        let period = TAU / rate;
        let a = c.state(0.0);
        let b = c.state(period);
        assert_abs_diff_eq!((a.position_m - b.position_m).norm(), 0.0, epsilon = 1e-9);
        assert_abs_diff_eq!(a.heading_rad, 0.3, epsilon = 1e-12);
        assert_abs_diff_eq!(
            c.state(1.0).heading_rad - a.heading_rad,
            rate,
            epsilon = 1e-9
        );
    }

    #[test]
    fn a_turn_that_does_not_fit_its_legs_is_an_error() {
        let pts = [
            Vector2::new(0.0, 0.0),
            Vector2::new(0.0, 50.0),
            Vector2::new(50.0, 50.0),
        ];
        let err = Track::through(&pts, 5.0, 1f64.to_radians(), false).expect_err("too tight");
        assert!(
            matches!(err, TrackError::TurnTooTight { index: 1, .. }),
            "{err}"
        );
    }

    #[test]
    fn an_open_track_stops_at_its_last_waypoint() {
        let pts = [Vector2::new(0.0, 0.0), Vector2::new(0.0, 100.0)];
        let t = Track::through(&pts, 5.0, 0.05, false).expect("track");
        let s = t.state(1000.0);
        assert_abs_diff_eq!(s.position_m.y, 100.0, epsilon = 1e-9);
        assert_eq!(s.velocity_mps, Vector2::zeros());
    }
}
