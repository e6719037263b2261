//! The `[plan]` and `[cost]` config tables: as written (serde, unknown keys
//! rejected, every key defaulted) and validated. Defaults are the seed paper's
//! figures where it gives them (method notes §4), documented where it does not.

use serde::Deserialize;

use crate::config::ConfigError;

/// `[plan]` as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawPlan {
    /// Cells along the longer side of the coverage grid.
    pub grid_cells: u32,
    /// Margin around the sensors' bounding box, metres.
    pub margin_m: f64,
    /// Rotation period the map assumes when `radar.period_s` is unset, seconds.
    pub period_s: f64,
    /// Error classes drawn as boundaries on the map, metres.
    pub thresholds_m: Vec<f64>,
    /// A cell whose dilution (CRLB DRMS over one bearing's cross-range error)
    /// exceeds this is marked near-singular.
    pub singular_hdop: f64,
    /// Networks with at most this many sites are optimised exactly (branch and
    /// bound); larger ones by a heuristic with a proven lower bound.
    pub exact_max_sites: u32,
    /// Cells along the longer side of the grid the region optimisation uses.
    pub optimize_grid_cells: u32,
    /// Positions sampled along each scenario vessel for the per-vessel report.
    pub positions_per_vessel: u32,
}

impl Default for RawPlan {
    fn default() -> Self {
        Self {
            grid_cells: 400,
            margin_m: 250.0,
            period_s: 2.4,
            thresholds_m: vec![1.0, 5.0, 10.0, 50.0],
            singular_hdop: 100.0,
            exact_max_sites: 16,
            optimize_grid_cells: 40,
            positions_per_vessel: 20,
        }
    }
}

/// `[cost]` as written: the expenditure model's parameters.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawCost {
    /// Installation cost L of one MRD, EUR (the paper: 2,000 to 10,000).
    pub install_eur_per_sensor: f64,
    /// Power of an operating MRD, watts (the paper: 9 W).
    pub power_w: f64,
    /// Power of an MRD in standby, watts (the paper: negligible).
    pub standby_power_w: f64,
    /// Energy price w1, EUR per kWh (not in the paper: a German tariff).
    pub energy_eur_per_kwh: f64,
    /// Data an operating MRD sends, MB per day (the paper: 15.64 minimum,
    /// 62.573 average, 432,000 worst case).
    pub data_mb_per_day: f64,
    /// Data packages on offer, per month: volume (MB) and price (EUR), the
    /// paper's IoT tariffs.
    pub tariff_volume_mb: Vec<f64>,
    pub tariff_price_eur: Vec<f64>,
    /// Horizon T the operating cost is summed over, days.
    pub horizon_days: f64,
}

impl Default for RawCost {
    fn default() -> Self {
        Self {
            install_eur_per_sensor: 6000.0,
            power_w: 9.0,
            standby_power_w: 0.0,
            energy_eur_per_kwh: 0.30,
            data_mb_per_day: 62.573,
            tariff_volume_mb: vec![100.0, 1000.0, 5000.0],
            tariff_price_eur: vec![6.60, 11.90, 29.55],
            horizon_days: 30.0,
        }
    }
}

/// Validated `[plan]`.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanConfig {
    pub grid_cells: u32,
    pub margin_m: f64,
    pub period_s: f64,
    pub thresholds_m: Vec<f64>,
    pub singular_hdop: f64,
    pub exact_max_sites: usize,
    pub optimize_grid_cells: u32,
    pub positions_per_vessel: usize,
}

/// Validated `[cost]`.
#[derive(Debug, Clone, PartialEq)]
pub struct CostConfig {
    pub install_eur_per_sensor: f64,
    pub power_w: f64,
    pub standby_power_w: f64,
    pub energy_eur_per_kwh: f64,
    pub data_mb_per_day: f64,
    /// (volume MB, price EUR) per package.
    pub tariff: Vec<(f64, f64)>,
    pub horizon_days: f64,
}

/// Both tables.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanSettings {
    pub plan: PlanConfig,
    pub cost: CostConfig,
}

impl Default for PlanSettings {
    fn default() -> Self {
        // The defaults validate (a test checks it).
        Self::validate(&RawPlan::default(), &RawCost::default()).unwrap_or_else(|_| unreachable!())
    }
}

fn positive(key: &'static str, value: f64) -> Result<f64, ConfigError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(ConfigError::OutOfRange {
            key,
            requirement: "a positive finite number",
            value,
        })
    }
}

fn non_negative(key: &'static str, value: f64) -> Result<f64, ConfigError> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(ConfigError::OutOfRange {
            key,
            requirement: "a finite number >= 0",
            value,
        })
    }
}

fn in_range(key: &'static str, value: u32, lo: u32, hi: u32) -> Result<u32, ConfigError> {
    if (lo..=hi).contains(&value) {
        Ok(value)
    } else {
        Err(ConfigError::OutOfRange {
            key,
            requirement: "within its documented range",
            value: f64::from(value),
        })
    }
}

impl PlanSettings {
    pub fn validate(p: &RawPlan, c: &RawCost) -> Result<Self, ConfigError> {
        let mut thresholds_m = Vec::with_capacity(p.thresholds_m.len());
        for t in &p.thresholds_m {
            thresholds_m.push(positive("plan.thresholds_m", *t)?);
        }
        thresholds_m.sort_by(f64::total_cmp);
        if c.tariff_volume_mb.len() != c.tariff_price_eur.len() || c.tariff_volume_mb.is_empty() {
            return Err(ConfigError::OutOfRange {
                key: "cost.tariff_price_eur",
                requirement: "one price per entry of cost.tariff_volume_mb (at least one)",
                value: c.tariff_price_eur.len() as f64,
            });
        }
        let mut tariff = Vec::with_capacity(c.tariff_volume_mb.len());
        for (v, e) in c.tariff_volume_mb.iter().zip(&c.tariff_price_eur) {
            tariff.push((
                positive("cost.tariff_volume_mb", *v)?,
                positive("cost.tariff_price_eur", *e)?,
            ));
        }
        Ok(Self {
            plan: PlanConfig {
                grid_cells: in_range("plan.grid_cells (2 to 4000)", p.grid_cells, 2, 4000)?,
                margin_m: non_negative("plan.margin_m", p.margin_m)?,
                period_s: positive("plan.period_s", p.period_s)?,
                thresholds_m,
                singular_hdop: positive("plan.singular_hdop", p.singular_hdop)?,
                exact_max_sites: in_range(
                    "plan.exact_max_sites (3 to 24)",
                    p.exact_max_sites,
                    3,
                    24,
                )? as usize,
                optimize_grid_cells: in_range(
                    "plan.optimize_grid_cells (2 to 200)",
                    p.optimize_grid_cells,
                    2,
                    200,
                )?,
                positions_per_vessel: in_range(
                    "plan.positions_per_vessel (1 to 1000)",
                    p.positions_per_vessel,
                    1,
                    1000,
                )? as usize,
            },
            cost: CostConfig {
                install_eur_per_sensor: non_negative(
                    "cost.install_eur_per_sensor",
                    c.install_eur_per_sensor,
                )?,
                power_w: non_negative("cost.power_w", c.power_w)?,
                standby_power_w: non_negative("cost.standby_power_w", c.standby_power_w)?,
                energy_eur_per_kwh: non_negative("cost.energy_eur_per_kwh", c.energy_eur_per_kwh)?,
                data_mb_per_day: non_negative("cost.data_mb_per_day", c.data_mb_per_day)?,
                tariff,
                horizon_days: positive("cost.horizon_days", c.horizon_days)?,
            },
        })
    }

    /// Reads the `plan` and `cost` tables out of a parsed file (removing them);
    /// absent tables take their defaults.
    pub fn take_from(table: &mut toml::Table) -> Result<Self, ConfigError> {
        let plan: RawPlan = match table.remove("plan") {
            Some(v) => v.try_into()?,
            None => RawPlan::default(),
        };
        let cost: RawCost = match table.remove("cost") {
            Some(v) => v.try_into()?,
            None => RawCost::default(),
        };
        Self::validate(&plan, &cost)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers_figures() {
        let s = PlanSettings::default();
        assert_eq!(s.cost.power_w, 9.0);
        assert_eq!(s.cost.data_mb_per_day, 62.573);
        assert_eq!(s.cost.tariff[1], (1000.0, 11.90));
        assert_eq!(s.plan.thresholds_m, vec![1.0, 5.0, 10.0, 50.0]);
    }

    #[test]
    fn a_tariff_without_prices_is_rejected() {
        let c = RawCost {
            tariff_price_eur: vec![1.0],
            ..RawCost::default()
        };
        let e = PlanSettings::validate(&RawPlan::default(), &c).expect_err("rejected");
        assert!(e.to_string().contains("cost.tariff_price_eur"), "{e}");
    }

    #[test]
    fn the_shipped_config_spells_out_every_planning_default() {
        let mut t: toml::Table =
            toml::from_str(include_str!("../../config/beamfix.toml")).expect("toml");
        for (section, n) in [("plan", 8), ("cost", 8)] {
            assert_eq!(
                t[section].as_table().expect(section).len(),
                n,
                "[{section}]"
            );
        }
        assert_eq!(
            PlanSettings::take_from(&mut t).expect("valid"),
            PlanSettings::default()
        );
    }

    #[test]
    fn an_unknown_plan_key_is_rejected() {
        let mut t: toml::Table = toml::from_str("[plan]\ngrid_cell = 3\n").expect("toml");
        assert!(PlanSettings::take_from(&mut t).is_err());
    }
}
