//! Which battery model an estimate's numbers belong to: the exponential discharge of chapter 5
//! (FW1) or the linear battery of chapter 4. The two are never mixed: a peer table follows one
//! [`ModelKind`] and refuses estimates of the other (`other_model`).

use super::*;
use crate::battery::{ExponentialBattery, LinearBattery, LinearDischarge};

/// The battery model of an [`Estimate`] with its parameters. postcard: the variant index
/// (0 = exponential, 1 = linear) then four `f64`. JSON: `{"exponential": {"v0", "k_b", "k_e",
/// "v_lb"}}` or `{"linear": {"k_e", "k_ch", "e_max", "e_lb"}}`.
///
/// With the linear model the estimate's `voltage` is the charge `E`, `v_m` is `E_min` and
/// `t_a` is `T_L` (4.12).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DischargeModel {
    /// (5.6): `v0` V, `k_b` V, `k_e` 1/s, `v_lb` V.
    Exponential(Discharge),
    /// (4.6): `k_e` V/s, `k_ch` V/s, `e_max` V, `e_lb` V.
    Linear(LinearDischarge),
}

/// Which model, without the numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelKind {
    /// Chapter 5's exponential discharge (FW1).
    #[default]
    Exponential,
    /// Chapter 4's linear battery, charging in place.
    Linear,
}

impl ModelKind {
    /// `"exponential"` or `"linear"`.
    pub fn as_str(self) -> &'static str {
        match self {
            ModelKind::Exponential => "exponential",
            ModelKind::Linear => "linear",
        }
    }
}

impl std::fmt::Display for ModelKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl From<Discharge> for DischargeModel {
    fn from(d: Discharge) -> Self {
        DischargeModel::Exponential(d)
    }
}

impl From<LinearDischarge> for DischargeModel {
    fn from(d: LinearDischarge) -> Self {
        DischargeModel::Linear(d)
    }
}

impl From<LinearBattery> for DischargeModel {
    fn from(b: LinearBattery) -> Self {
        DischargeModel::Linear(b.into())
    }
}

impl DischargeModel {
    /// Which model.
    pub fn kind(&self) -> ModelKind {
        match self {
            DischargeModel::Exponential(_) => ModelKind::Exponential,
            DischargeModel::Linear(_) => ModelKind::Linear,
        }
    }

    /// The exponential parameters, if it is that model.
    pub fn exponential(&self) -> Option<&Discharge> {
        match self {
            DischargeModel::Exponential(d) => Some(d),
            DischargeModel::Linear(_) => None,
        }
    }

    /// The exponential parameters, mutably (tests, what-if tools).
    pub fn exponential_mut(&mut self) -> Option<&mut Discharge> {
        match self {
            DischargeModel::Exponential(d) => Some(d),
            DischargeModel::Linear(_) => None,
        }
    }

    /// The linear parameters, if it is that model.
    pub fn linear(&self) -> Option<&LinearDischarge> {
        match self {
            DischargeModel::Linear(d) => Some(d),
            DischargeModel::Exponential(_) => None,
        }
    }

    /// V, the lowest admissible level: `V_lb` or `E_lb`.
    pub fn lower_bound(&self) -> f64 {
        match self {
            DischargeModel::Exponential(d) => d.v_lb,
            DischargeModel::Linear(d) => d.e_lb,
        }
    }

    /// V, the span from full to the lower bound: `V0 − V_lb` or `E_max − E_lb`.
    pub fn span(&self) -> f64 {
        match self {
            DischargeModel::Exponential(d) => d.v0 - d.v_lb,
            DischargeModel::Linear(d) => d.e_max - d.e_lb,
        }
    }

    /// s, the arrival time of level `v` against target `v_m`: (5.20) or (4.12). `None` for
    /// parameters that make no model.
    pub fn arrival_time(&self, v: f64, v_m: f64) -> Option<f64> {
        match self {
            DischargeModel::Exponential(d) => exponential(d).map(|b| b.arrival_time(v, v_m)),
            DischargeModel::Linear(d) => d.build().ok().map(|b| b.arrival_time(v, v_m)),
        }
    }

    /// s, from full down to the lower bound: `T_a,full` (5.19) or `(E_max − E_lb)/k_e` (4.12);
    /// NaN for parameters that make no model.
    pub fn t_a_full(&self) -> f64 {
        match self {
            DischargeModel::Exponential(d) => {
                exponential(d).map_or(f64::NAN, |b| b.full_discharge_time(d.v_lb))
            }
            DischargeModel::Linear(d) => d
                .build()
                .map_or(f64::NAN, |b| b.arrival_time(d.e_max, d.e_lb)),
        }
    }

    /// s, model time for the level to fall from `from` to `to` while discharging. For the
    /// exponential model infinite once `to` is at or below its asymptote (no model time is
    /// long enough); −∞ or NaN if only `from` is.
    pub fn elapsed(&self, from: f64, to: f64) -> f64 {
        match self {
            DischargeModel::Exponential(d) => {
                let (a, b) = (d.k_b + from - d.v0, d.k_b + to - d.v0);
                if b <= 0.0 {
                    return f64::INFINITY;
                }
                (a / b).ln() / d.k_e
            }
            DischargeModel::Linear(d) => (from - to) / d.k_e,
        }
    }
}

fn exponential(d: &Discharge) -> Option<ExponentialBattery> {
    ExponentialBattery::new(d.v0, d.k_b, d.k_e).ok()
}

/// Every number finite (checked before any range, so NaN reads as NaN).
pub(super) fn model_finite(m: &DischargeModel) -> Result<(), WireError> {
    match m {
        DischargeModel::Exponential(d) => {
            finite("discharge.v0", d.v0)?;
            finite("discharge.k_b", d.k_b)?;
            finite("discharge.k_e", d.k_e)?;
            finite("discharge.v_lb", d.v_lb)?;
        }
        DischargeModel::Linear(d) => {
            finite("discharge.k_e", d.k_e)?;
            finite("discharge.k_ch", d.k_ch)?;
            finite("discharge.e_max", d.e_max)?;
            finite("discharge.e_lb", d.e_lb)?;
        }
    }
    Ok(())
}

impl Validate for LinearDischarge {
    fn validate(&self) -> Result<(), WireError> {
        model_finite(&DischargeModel::Linear(*self))?;
        positive("discharge.k_e", self.k_e)?;
        positive("discharge.k_ch", self.k_ch)?;
        positive("discharge.e_max", self.e_max)?;
        positive("discharge.e_lb", self.e_lb)?;
        if self.e_lb >= self.e_max {
            return Err(invalid(
                "discharge.e_lb",
                format!("must be below e_max = {}, got {}", self.e_max, self.e_lb),
            ));
        }
        Ok(())
    }
}

impl Validate for DischargeModel {
    fn validate(&self) -> Result<(), WireError> {
        match self {
            DischargeModel::Exponential(d) => d.validate(),
            DischargeModel::Linear(d) => d.validate(),
        }
    }
}
