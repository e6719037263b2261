//! Where a sensor geometry is singular or nearly so (the paper's topological
//! analysis, with the corrections of method notes §2.9): fewer than three
//! sensors fix nothing; sensors all on one line fix every position off that line
//! (the oriented swept angles tell its sides apart) but none on it; for a trio,
//! the circle through all three (the "danger circle" of resection, where the two
//! position circles coincide) is singular, and on the lines through its pairs the
//! paper's circles do not exist. Larger sets are singular only where the map's
//! dilution says so, so the map marks cells above `plan.singular_hdop` too.

use nalgebra::Vector2;

use super::PlanError;

/// Relative spread across the best-fit line below which sensors are collinear.
const COLLINEAR_TOLERANCE: f64 = 1e-6;

/// A danger circle: through the three sensors of a trio, local metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DangerCircle {
    pub centre_m: Vector2<f64>,
    pub radius_m: f64,
}

/// The singular features of an active set, for drawing.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Topology {
    pub danger_circles: Vec<DangerCircle>,
    /// Lines through two sensors, as (point, unit direction).
    pub lines: Vec<(Vector2<f64>, Vector2<f64>)>,
}

/// Rejects a set that can fix no position: fewer than three sensors.
pub fn check_set(sensors_m: &[Vector2<f64>]) -> Result<(), PlanError> {
    if sensors_m.len() < 3 {
        return Err(PlanError::TooFewSensors {
            needed: 3,
            got: sensors_m.len(),
        });
    }
    Ok(())
}

/// A note for the user when the sensors are all on one line.
#[must_use]
pub fn collinear_note(sensors_m: &[Vector2<f64>]) -> Option<String> {
    (sensors_m.len() >= 3 && collinear(sensors_m)).then(|| {
        format!(
            "all {} sensors lie on one line: positions on that line (and its extension) cannot be fixed",
            sensors_m.len()
        )
    })
}

/// Whether the points lie on one line (to a millionth of their extent).
#[must_use]
pub fn collinear(points_m: &[Vector2<f64>]) -> bool {
    let n = points_m.len() as f64;
    let mean = points_m.iter().sum::<Vector2<f64>>() / n;
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in points_m {
        let d = p - mean;
        sxx += d.x * d.x;
        sxy += d.x * d.y;
        syy += d.y * d.y;
    }
    let m = nalgebra::Matrix2::new(sxx, sxy, sxy, syy);
    let (l1, l2, _) = crate::solver::geometry::eigen_sym2(&m);
    !(l2.max(0.0).sqrt() > COLLINEAR_TOLERANCE * l1.max(0.0).sqrt())
}

/// The circle through three points, `None` when they are collinear.
#[must_use]
pub fn circumcircle(a: Vector2<f64>, b: Vector2<f64>, c: Vector2<f64>) -> Option<DangerCircle> {
    let (ab, ac) = (b - a, c - a);
    let d = 2.0 * (ab.x * ac.y - ab.y * ac.x);
    let scale = ab.norm_squared().max(ac.norm_squared());
    if !(d.abs() > 1e-12 * scale) {
        return None;
    }
    let (b2, c2) = (ab.norm_squared(), ac.norm_squared());
    let centre = Vector2::new(ac.y * b2 - ab.y * c2, ab.x * c2 - ac.x * b2) / d;
    Some(DangerCircle {
        centre_m: a + centre,
        radius_m: centre.norm(),
    })
}

/// The features to draw for an active set: for a trio, its danger circle and
/// the three lines through its pairs; nothing for larger sets (their singular
/// regions, if any, show in the dilution).
#[must_use]
pub fn topology(sensors_m: &[Vector2<f64>]) -> Topology {
    let mut t = Topology::default();
    if sensors_m.len() >= 3 && collinear(sensors_m) {
        let (a, b) = (sensors_m[0], sensors_m[sensors_m.len() - 1]);
        let far = sensors_m
            .iter()
            .max_by(|p, q| (*p - a).norm().total_cmp(&(*q - a).norm()))
            .copied()
            .unwrap_or(b);
        if (far - a).norm() > 0.0 {
            t.lines.push((a, (far - a) / (far - a).norm()));
        }
        return t;
    }
    if let [a, b, c] = sensors_m {
        t.danger_circles.extend(circumcircle(*a, *b, *c));
        for (p, q) in [(a, b), (b, c), (a, c)] {
            let d = q - p;
            if d.norm() > 0.0 {
                t.lines.push((*p, d / d.norm()));
            }
        }
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn collinear_sensors_fix_positions_off_their_line_only() {
        let s = [
            Vector2::new(0.0, 0.0),
            Vector2::new(300.0, 0.0),
            Vector2::new(600.0, 0.0),
            Vector2::new(900.0, 0.0),
        ];
        assert!(check_set(&s).is_ok());
        let note = collinear_note(&s).expect("a note");
        assert!(note.contains("on one line"), "{note}");
        assert_eq!(topology(&s).lines.len(), 1);
        let bound = |p| {
            crate::solver::fisher::crlb_static(&s, &[1e-4; 4], p, 2.4, 2, false)
                .map(|m| crate::solver::drms(&m))
        };
        let off = bound(Vector2::new(450.0, 400.0)).expect("off the line");
        let on = bound(Vector2::new(1200.0, 0.0)).unwrap_or(f64::INFINITY);
        assert!(on > 1e3 * off, "{on} vs {off}");
        assert!(collinear_note(&s[..3]).is_some());
        assert!(collinear_note(&[s[0], s[1], Vector2::new(0.0, 300.0)]).is_none());
    }

    #[test]
    fn two_sensors_are_too_few() {
        let s = [Vector2::new(0.0, 0.0), Vector2::new(300.0, 10.0)];
        assert_eq!(
            check_set(&s),
            Err(PlanError::TooFewSensors { needed: 3, got: 2 })
        );
    }

    #[test]
    fn the_danger_circle_passes_through_its_trio() {
        let (a, b, c) = (
            Vector2::new(0.0, 0.0),
            Vector2::new(400.0, 100.0),
            Vector2::new(100.0, 500.0),
        );
        let k = circumcircle(a, b, c).expect("circle");
        for p in [a, b, c] {
            assert!(((p - k.centre_m).norm() - k.radius_m).abs() < 1e-9);
        }
    }

    #[test]
    fn on_the_danger_circle_the_trio_has_no_bound() {
        let (a, b, c) = (
            Vector2::new(0.0, 0.0),
            Vector2::new(400.0, 100.0),
            Vector2::new(100.0, 500.0),
        );
        let k = circumcircle(a, b, c).expect("circle");
        // A point of the circle away from the sensors, and one well inside.
        let on = k.centre_m + k.radius_m * Vector2::new(-0.6, -0.8);
        let inside = k.centre_m;
        let bound = |p| {
            crate::solver::fisher::crlb_static(&[a, b, c], &[1e-4; 3], p, 2.4, 2, true)
                .map(|m| crate::solver::drms(&m))
        };
        let on_drms = bound(on).unwrap_or(f64::INFINITY);
        let inside_drms = bound(inside).expect("inside");
        assert!(on_drms > 1e3 * inside_drms, "{on_drms} vs {inside_drms}");
    }
}
