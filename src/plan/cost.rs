//! The expenditure model (method notes §4): installation `N * L`, plus operation
//! `sum_t sum_n op_n(t) (e_n(t) w1 + tr_n(t) w2)` over a horizon, a sensor in
//! standby (`op_n = 0`) drawing its standby power and sending nothing.
//!
//! `e_n(t)` is the energy of one sensor over a step (kWh, from its power), `w1`
//! the energy price (EUR/kWh); `tr_n(t)` the data it sends over the step (MB, from
//! its daily volume), `w2` the effective data price (EUR/MB): the cheapest way to
//! buy a month's volume from one of the tariff's packages.

use super::settings::CostConfig;

/// Days in the month a data package covers (365.25 / 12).
pub const DAYS_PER_MONTH: f64 = 30.4375;
const S_PER_DAY: f64 = 86_400.0;
const S_PER_HOUR: f64 = 3_600.0;

/// The paper's data volumes of one MRD, MB per day.
pub const DATA_MIN_MB_PER_DAY: f64 = 15.64;
pub const DATA_AVERAGE_MB_PER_DAY: f64 = 62.573;
/// 4 Mbit/s without a break.
pub const DATA_WORST_MB_PER_DAY: f64 = 432_000.0;

/// One expenditure, EUR, by part.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Expenditure {
    pub installation_eur: f64,
    pub energy_eur: f64,
    pub data_eur: f64,
}

impl Expenditure {
    #[must_use]
    pub fn operation_eur(&self) -> f64 {
        self.energy_eur + self.data_eur
    }

    #[must_use]
    pub fn total_eur(&self) -> f64 {
        self.installation_eur + self.operation_eur()
    }
}

/// The cheapest way to buy `volume_mb` a month from one package of the tariff
/// (as many packages as needed): (price EUR, package index).
#[must_use]
pub fn monthly_data_price(tariff: &[(f64, f64)], volume_mb: f64) -> (f64, usize) {
    let mut best = (f64::INFINITY, 0);
    for (k, (vol, price)) in tariff.iter().enumerate() {
        let packages = (volume_mb / vol).ceil().max(1.0);
        let eur = packages * price;
        if eur < best.0 {
            best = (eur, k);
        }
    }
    best
}

/// The model with its derived unit prices.
#[derive(Debug, Clone, PartialEq)]
pub struct CostModel {
    pub cfg: CostConfig,
    /// Effective data price w2, EUR per MB.
    pub data_eur_per_mb: f64,
}

impl CostModel {
    #[must_use]
    pub fn new(cfg: &CostConfig) -> Self {
        let monthly_mb = cfg.data_mb_per_day * DAYS_PER_MONTH;
        let data_eur_per_mb = if monthly_mb > 0.0 {
            monthly_data_price(&cfg.tariff, monthly_mb).0 / monthly_mb
        } else {
            0.0
        };
        Self {
            cfg: cfg.clone(),
            data_eur_per_mb,
        }
    }

    /// Operating cost of one sensor switched on for `on_s` and in standby for
    /// `standby_s` seconds: (energy EUR, data EUR).
    #[must_use]
    pub fn operation(&self, on_s: f64, standby_s: f64) -> (f64, f64) {
        let kwh =
            (self.cfg.power_w * on_s + self.cfg.standby_power_w * standby_s) / S_PER_HOUR / 1000.0;
        let mb = self.cfg.data_mb_per_day * on_s / S_PER_DAY;
        (kwh * self.cfg.energy_eur_per_kwh, mb * self.data_eur_per_mb)
    }

    /// `Exp_total` of `installed` sensors whose on-times (sensor-seconds) over a
    /// horizon of `horizon_s` add up to `on_sensor_s`.
    #[must_use]
    pub fn expenditure(&self, installed: usize, on_sensor_s: f64, horizon_s: f64) -> Expenditure {
        let standby = (installed as f64 * horizon_s - on_sensor_s).max(0.0);
        let (energy_eur, data_eur) = self.operation(on_sensor_s, standby);
        Expenditure {
            installation_eur: installed as f64 * self.cfg.install_eur_per_sensor,
            energy_eur,
            data_eur,
        }
    }

    /// The configured horizon, seconds.
    #[must_use]
    pub fn horizon_s(&self) -> f64 {
        self.cfg.horizon_days * S_PER_DAY
    }

    /// Installation plus the horizon's operation of one site always on, EUR: the
    /// cost a site adds to a network.
    #[must_use]
    pub fn site_eur(&self) -> f64 {
        self.expenditure(1, self.horizon_s(), self.horizon_s())
            .total_eur()
    }

    /// Operation of one sensor for one second, EUR (the weight of `op_n(t)`).
    #[must_use]
    pub fn on_eur_per_s(&self) -> f64 {
        let (e, d) = self.operation(1.0, 0.0);
        let (se, _) = self.operation(0.0, 1.0);
        e + d - se
    }
}

/// The readable breakdown `beamfix plan cost` prints.
#[must_use]
pub fn report(model: &CostModel, installed: usize) -> String {
    use std::fmt::Write as _;
    let c = &model.cfg;
    let mut s = String::new();
    let day_wh = c.power_w * 24.0;
    let _ = writeln!(
        s,
        "Expenditure model (method notes §4), {installed} sensors"
    );
    let _ = writeln!(
        s,
        "  energy per sensor: {:.0} W -> {:.0} Wh/day, {:.3} kWh/week, {:.2} kWh/month (30 d)",
        c.power_w,
        day_wh,
        day_wh * 7.0 / 1000.0,
        day_wh * 30.0 / 1000.0
    );
    let _ = writeln!(
        s,
        "  energy price w1: {:.3} EUR/kWh; data price w2: {:.5} EUR/MB at {:.3} MB/day",
        c.energy_eur_per_kwh, model.data_eur_per_mb, c.data_mb_per_day
    );
    let _ = writeln!(
        s,
        "  data cost per sensor and month (cheapest package of the tariff):"
    );
    for (label, mb) in [
        ("minimum", DATA_MIN_MB_PER_DAY),
        ("average", DATA_AVERAGE_MB_PER_DAY),
        ("worst case", DATA_WORST_MB_PER_DAY),
        ("configured", c.data_mb_per_day),
    ] {
        let monthly = mb * DAYS_PER_MONTH;
        let (eur, k) = monthly_data_price(&c.tariff, monthly);
        let _ = writeln!(
            s,
            "    {label:>10}: {monthly:>12.1} MB/month -> {eur:>10.2} EUR ({} x {:.0} MB package)",
            (monthly / c.tariff[k].0).ceil().max(1.0),
            c.tariff[k].0
        );
    }
    let e = model.expenditure(
        installed,
        installed as f64 * model.horizon_s(),
        model.horizon_s(),
    );
    let _ = writeln!(
        s,
        "  over {:.0} days, all on: installation {:.0} EUR (N*L = {} x {:.0}), energy {:.2} EUR, data {:.2} EUR, total {:.2} EUR",
        c.horizon_days,
        e.installation_eur,
        installed,
        c.install_eur_per_sensor,
        e.energy_eur,
        e.data_eur,
        e.total_eur()
    );
    for l in [2000.0, 10_000.0] {
        let _ = writeln!(
            s,
            "    with L = {l:.0} EUR (the paper's range): total {:.2} EUR",
            e.total_eur() - e.installation_eur + installed as f64 * l
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::settings::PlanSettings;

    #[test]
    fn the_average_volume_buys_two_gigabyte_packages() {
        let t = PlanSettings::default().cost.tariff;
        // 62.573 MB/day is 1.9 GB a month: two 1 GB packages beat 19 of 100 MB
        // and one of 5 GB.
        let (eur, k) = monthly_data_price(&t, DATA_AVERAGE_MB_PER_DAY * DAYS_PER_MONTH);
        assert_eq!(k, 1);
        assert!((eur - 23.80).abs() < 1e-9);
    }

    #[test]
    fn a_sensor_in_standby_costs_only_its_standby_power() {
        let mut cfg = PlanSettings::default().cost;
        cfg.standby_power_w = 1.0;
        let m = CostModel::new(&cfg);
        let (e, d) = m.operation(0.0, 3600.0 * 1000.0);
        assert!((e - cfg.energy_eur_per_kwh).abs() < 1e-12);
        assert_eq!(d, 0.0);
    }

    #[test]
    fn expenditure_is_installation_plus_operation() {
        let cfg = PlanSettings::default().cost;
        let m = CostModel::new(&cfg);
        let horizon = m.horizon_s();
        let all = m.expenditure(6, 6.0 * horizon, horizon);
        assert_eq!(all.installation_eur, 6.0 * cfg.install_eur_per_sensor);
        // 9 W for 30 days is 6.48 kWh per sensor.
        assert!((all.energy_eur - 6.0 * 6.48 * cfg.energy_eur_per_kwh).abs() < 1e-9);
        let half = m.expenditure(6, 3.0 * horizon, horizon);
        assert!((half.operation_eur() - 0.5 * all.operation_eur()).abs() < 1e-9);
    }
}
