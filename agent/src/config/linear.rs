//! `[linear]`: chapter 4's settings (`mode = "linear"`): the linear battery (4.6), the gains
//! of its barriers and of Algorithm 1, and the separation `δ_t`. The station is `[station]`,
//! the speed limit `model.u_max`.

use homeward_common::battery::{LinearBattery, LinearDischarge, TABLE_4_1};
use homeward_common::capacity::linear_e_m_bar;
use homeward_common::cbf::CbfError;
use homeward_common::check::{positive, ValueError};
use homeward_common::linear::{LinearError, LinearGains, LinearParams, SECTION_4_5_1_DELTA_T};
use homeward_transport::config::ConfigError;
use serde::{Deserialize, Serialize};

use super::AgentConfig;

/// `[linear.battery]`: the linear battery (4.6). Defaults: Table 4.1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinearBatterySettings {
    /// V/s, discharge rate `k_e` outside the charging region. Default 0.012.
    pub k_e: f64,
    /// V/s, charge rate `k_ch` inside it. Default 0.5.
    pub k_ch: f64,
    /// V, full charge `E_max`. Default 13.2.
    pub e_max: f64,
    /// V, lowest admissible charge `E_lb`, below `e_max`. Default 10.
    pub e_lb: f64,
}

impl Default for LinearBatterySettings {
    fn default() -> Self {
        let d = LinearDischarge::from(TABLE_4_1);
        Self {
            k_e: d.k_e,
            k_ch: d.k_ch,
            e_max: d.e_max,
            e_lb: d.e_lb,
        }
    }
}

impl LinearBatterySettings {
    /// The validated model; the error names the field (`linear.battery.k_e`, …).
    pub fn build(&self) -> Result<LinearBattery, ConfigError> {
        LinearBattery::new(self.k_e, self.k_ch, self.e_max, self.e_lb).map_err(|e| {
            let field = match &e {
                homeward_common::battery::BatteryError::Value(v) => v.name,
                _ => "e_lb",
            };
            ConfigError::invalid(format!("linear.battery.{field}"), e.to_string())
        })
    }
}

/// `[linear]` (chapter 4, `mode = "linear"`). Gains the thesis leaves unstated default to
/// ours for §4.5.1 (`homeward_common::linear::LinearGains`, reasoned in docs/fw-linear.md).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinearSettings {
    /// The battery. Default Table 4.1.
    pub battery: LinearBatterySettings,
    /// s (fleet), the separation of arrivals `δ_t`. Default 20 (§4.5.1).
    pub delta_t: f64,
    /// V, `k_c` of `h_s` (4.7). Default 0.2.
    pub k_c: f64,
    /// V, `k_ov` of `h_ov` (4.19); at least `k_ch δ / u_max`. Default 0.5.
    pub k_ov: f64,
    /// 1/s, `β_h` of (4.13), outside the region. Default 1.
    pub beta_h: f64,
    /// 1/s, `β_l` of (4.13), inside; below `beta_h`. Default 0.001.
    pub beta_l: f64,
    /// 1/s, the class-K gain of `h_ov`. Default 5.
    pub beta_ov: f64,
    /// `γ_h` of (4.46)–(4.47). Default 0.5.
    pub gamma_h: f64,
    /// `κ` of (4.26). Default 0.5.
    pub kappa: f64,
    /// `ρ ∈ [0, 1)` of (4.26) and (4.46). Default 0.5.
    pub rho: f64,
    /// 1/V, `k_p` of (4.24). Default 1.
    pub k_p: f64,
    /// s, `|T_Li − T_Lj|` below this is a tie split by robot id. Default 0.01.
    pub tie_floor: f64,
    /// V, the initial `E_min`, in `[E_lb + margin, Ē_m]` (4.28). Unset (default): scheduled
    /// by `model.fleet_index`: `Ē_m − index · k_e δ_t`, so that robots leaving full arrive
    /// `δ_t` apart (at least `E_lb` plus one second of discharge).
    pub initial_e_min: Option<f64>,
}

impl Default for LinearSettings {
    fn default() -> Self {
        let g = LinearGains::default();
        Self {
            battery: LinearBatterySettings::default(),
            delta_t: SECTION_4_5_1_DELTA_T,
            k_c: g.k_c,
            k_ov: g.k_ov,
            beta_h: g.beta_h,
            beta_l: g.beta_l,
            beta_ov: g.beta_ov,
            gamma_h: g.gamma_h,
            kappa: g.kappa,
            rho: g.rho,
            k_p: g.k_p,
            tie_floor: g.tie_floor,
            initial_e_min: None,
        }
    }
}

impl LinearSettings {
    /// The gains as the core takes them.
    pub fn gains(&self) -> LinearGains {
        LinearGains {
            k_c: self.k_c,
            k_ov: self.k_ov,
            beta_h: self.beta_h,
            beta_l: self.beta_l,
            beta_ov: self.beta_ov,
            gamma_h: self.gamma_h,
            kappa: self.kappa,
            rho: self.rho,
            k_p: self.k_p,
            tie_floor: self.tie_floor,
        }
    }
}

/// The configuration field a core chapter-4 error is about.
fn linear_field(e: &LinearError) -> String {
    match e {
        LinearError::Value(ValueError { name, .. }) => match *name {
            "u_max" => "model.u_max".to_owned(),
            n => format!("linear.{n}"),
        },
        LinearError::Cbf(CbfError::Value(ValueError { name, .. })) => format!("station.{name}"),
        LinearError::Cbf(_) => "station".to_owned(),
    }
}

/// V, the `E_min` floor the core keeps: `E_lb` plus one second of discharge.
fn e_min_floor(b: &LinearBattery) -> f64 {
    b.e_lb() + b.k_e()
}

impl AgentConfig {
    /// Chapter 4's parameters (validated): `[linear]`, `[station]` and `model.u_max`.
    pub fn linear_params(&self) -> Result<LinearParams, ConfigError> {
        let l = &self.linear;
        let battery = l.battery.build()?;
        let p = LinearParams {
            battery,
            station: self.station.charging_station(),
            delta_t: l.delta_t,
            gains: l.gains(),
            u_max: self.model.u_max,
        };
        p.validate()
            .map_err(|e| ConfigError::invalid(linear_field(&e), e.to_string()))?;
        Ok(p)
    }

    /// V, the initial `E_min` (configured, or scheduled by `model.fleet_index`).
    pub fn initial_e_min(&self, p: &LinearParams) -> f64 {
        self.linear.initial_e_min.unwrap_or_else(|| {
            let b = &p.battery;
            let top = linear_e_m_bar(b, p.delta_t);
            let k = self.model.fleet_index as f64;
            (top - k * b.k_e() * p.delta_t).max(e_min_floor(b))
        })
    }

    /// The `[linear]` checks beyond the core's: a configured `initial_e_min` in range, and
    /// no setting of another framework that this one cannot honour.
    pub(super) fn validate_linear(&self) -> Result<(), ConfigError> {
        let p = self.linear_params()?;
        positive("linear.delta_t", self.linear.delta_t)?;
        let b = &p.battery;
        let top = linear_e_m_bar(b, p.delta_t);
        if top <= e_min_floor(b) {
            return Err(ConfigError::invalid(
                "linear.delta_t",
                format!(
                    "{} s leaves no E_min: E_m,bar (4.28) = {top:.4} V is not above E_lb + k_e = {:.4} V",
                    p.delta_t,
                    e_min_floor(b)
                ),
            ));
        }
        if let Some(e) = self.linear.initial_e_min {
            if !(e.is_finite() && e >= e_min_floor(b) && e <= top) {
                return Err(ConfigError::invalid(
                    "linear.initial_e_min",
                    format!(
                        "{e} V must lie in [E_lb + k_e, E_m,bar] = [{:.4}, {top:.4}] V",
                        e_min_floor(b)
                    ),
                ));
            }
        }
        if let Some(v) = self.control.voltage_max {
            if !(v.is_finite() && v >= b.e_max()) {
                return Err(ConfigError::invalid(
                    "control.voltage_max",
                    format!(
                        "{v} V must be at least E_max = {} V (a full battery must read as plausible)",
                        b.e_max()
                    ),
                ));
            }
        }
        Ok(())
    }
}
