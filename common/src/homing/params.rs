//! FW2's configuration: the robot model, the gains, the return policy and the parameters, validated.

use super::*;
use crate::check::{finite, non_negative, positive, require, ValueError};

/// Why the parameters were refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HomingError {
    #[error(transparent)]
    Power(#[from] PowerError),
    #[error(transparent)]
    Path(#[from] PathError),
    #[error(transparent)]
    Value(#[from] ValueError),
}

/// The robot's motion and power model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum RobotModel {
    /// `ẋ = u`, `P(u)` of (6.5).
    SingleIntegrator { power: PowerModel },
    /// A unicycle driven through the handle map (6.49)–(6.50), `P_u(v, ω)` of (6.51), with the
    /// turning reserve `δ̃` of (6.54).
    Unicycle {
        power: UnicyclePower,
        reserve: TurningReserve,
    },
}

impl Default for RobotModel {
    fn default() -> Self {
        Self::Unicycle {
            power: UnicyclePower::default(),
            reserve: TurningReserve::default(),
        }
    }
}

impl RobotModel {
    /// The straight-line model `P(u)` the barrier prices the return with.
    pub fn linear(&self) -> PowerModel {
        match self {
            Self::SingleIntegrator { power } => *power,
            Self::Unicycle { power, .. } => power.linear(),
        }
    }
}

/// Class-K gains of the three barriers (1/s).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HomingGains {
    /// `γ_e` of (6.16).
    pub gamma_e: f64,
    /// `γ_b` of (6.18).
    pub gamma_b: f64,
    /// `γ_d` of (6.20).
    pub gamma_d: f64,
}

impl Default for HomingGains {
    fn default() -> Self {
        Self {
            gamma_e: 1.0,
            gamma_b: 1.0,
            gamma_d: 1.0,
        }
    }
}

/// When the reference point starts home.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ReturnPolicy {
    /// The energy barrier decides (ES-CBF).
    EsCbf,
    /// Baseline (6.76): home at `v_r` once `(E_nom − E)/E_nom ≤ tau`.
    Threshold { tau: f64 },
}

/// FW2's settings as a configuration writes them (the agent's `[path]`, a maze run's
/// `homing`): everything but the speed limit and the station, which the robot's and the
/// site's own settings give. Fields left out take their defaults.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HomingSettings {
    /// J, the energy budget `E_nom`. Default 12000.
    pub e_nom: f64,
    /// m/s, return speed `v_r` of the reference; `v_r ≤ sqrt(m0/m2) ≤ u_max` (Lemma 12).
    /// Default 0.5.
    pub v_r: f64,
    /// m, the tracking distance `d`, `0 < d < δ` (6.19). Default 0.15 (below the default
    /// station radius, 0.3 m).
    pub tracking: f64,
    /// m, `δ_m ≤ δ − d` (6.30); `None` (default) takes `δ − d`.
    pub delta_m: Option<f64>,
    /// m, how far beyond `d` the robot may lag the reference and still arrive inside its
    /// budget: a unicycle turning at its rate limit falls behind by a few decimetres, which
    /// Proposition 2 does not allow for. Costs `(P(v_r)/v_r) lag_slack` joules per return.
    /// Default 0.3.
    pub lag_slack: f64,
    /// 1/s, class-K gains `gamma_e`, `gamma_b`, `gamma_d` of (6.16), (6.18), (6.20). Default 1.
    pub gains: HomingGains,
    /// 1/s, `k_w` of (6.37): how fast the first waypoint follows the robot. Default 10.
    pub track_gain: f64,
    /// m, the path freezes once the reference is this far along it: `ε_a = this / L` (6.38).
    /// Must be well below `d` (Proposition 3). Default 0.05.
    pub freeze_distance: f64,
    /// ES-CBF only: a frozen path is replaced by a new plan that leaves `h_e` at least
    /// `readmit_above` above `energy_margin` with the reference back at the robot (`s = 0`),
    /// and the return is called off. A reference pushed ahead while the budget is still large
    /// (by a drift of the price) then costs one planning period, not the sortie. `false` keeps
    /// the thesis's rule (6.38): frozen until the station. Default true.
    pub readmit: bool,
    /// J, see `readmit`. Default 100.
    pub readmit_above: f64,
    /// `κ` of SPC (6.43), in (0, 1). Default 0.9.
    pub kappa: f64,
    /// J, kept back from `E_nom`: the CBF condition holds in continuous time, but between
    /// samples the robot draws up to `P dt` before the next correction. Default 10.
    pub energy_margin: f64,
    /// Path smoothing (6.6)–(6.10): `sharpness` 1/m (10), `end_stretch` (20).
    pub smoothing: Smoothing,
    /// Motion and power model: `{ type = "unicycle", power = {...}, reserve = {...} }`
    /// (default: the Scout Mini fit (6.75) + 20 W, handle 0.3 m) or
    /// `{ type = "single_integrator", power = { m0, m1, m2 } }`.
    pub robot: RobotModel,
    /// `{ type = "es_cbf" }` (default) or `{ type = "threshold", tau = 0.3 }` (baseline 6.76).
    pub policy: ReturnPolicy,
    /// The nominal once the path is frozen: `"reference"` (default, follow the reference) or
    /// `"mission"` (keep `u_nom`, as (6.41) is written).
    pub return_nominal: ReturnNominal,
}

impl Default for HomingSettings {
    fn default() -> Self {
        Self {
            e_nom: 12_000.0,
            v_r: 0.5,
            tracking: 0.15,
            delta_m: None,
            lag_slack: 0.3,
            gains: HomingGains::default(),
            track_gain: 10.0,
            freeze_distance: 0.05,
            readmit: true,
            readmit_above: 100.0,
            kappa: 0.9,
            energy_margin: 10.0,
            smoothing: Smoothing::default(),
            robot: RobotModel::default(),
            policy: ReturnPolicy::EsCbf,
            return_nominal: ReturnNominal::default(),
        }
    }
}

/// Everything FW2 needs to know, validated by [`HomingParams::validate`]: the settings, the
/// speed limit and the station.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HomingParams {
    pub settings: HomingSettings,
    /// m/s, the speed limit `u_max`.
    pub u_max: f64,
    /// The station centre (the path's last waypoint) and its radius `δ`.
    pub station: ChargingStation,
}

/// What the QP stays close to once the robot is on its way home.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReturnNominal {
    /// Follow the reference `d` behind it: `∂x_r/∂s η + ∂x_r/∂t − γ_d (x − x_r + d t̂)`,
    /// with `t̂` the path's direction, at most `u_max`.
    #[default]
    Reference,
    /// Keep the mission's `u_nom` (the thesis's QP (6.41) as written).
    Mission,
}

/// A 1 m station at the origin, a 1 m/s speed limit and `d` = 0.5 m (the maze runs').
impl Default for HomingParams {
    fn default() -> Self {
        Self {
            settings: HomingSettings {
                tracking: 0.5,
                ..HomingSettings::default()
            },
            u_max: 1.0,
            station: ChargingStation {
                center: Vec2::zeros(),
                radius: 1.0,
            },
        }
    }
}

impl HomingParams {
    /// `δ_m`, m.
    pub fn delta_m(&self) -> f64 {
        self.settings
            .delta_m
            .unwrap_or(self.station.radius - self.settings.tracking)
    }

    /// Refuse what would break the guarantee; report Lemma 12's margins.
    pub fn validate(&self) -> Result<ReturnStability, HomingError> {
        positive("e_nom", self.settings.e_nom)?;
        let delta = self.station.radius;
        positive("station.radius", delta)?;
        finite("station.center.x", self.station.center.x)?;
        finite("station.center.y", self.station.center.y)?;
        require(
            "tracking",
            self.settings.tracking,
            self.settings.tracking > 0.0 && self.settings.tracking < delta,
            "the tracking distance d must satisfy 0 < d < δ (6.19)",
        )?;
        non_negative("lag_slack", self.settings.lag_slack)?;
        let dm = self.delta_m();
        require(
            "delta_m",
            dm,
            dm >= 0.0 && dm <= delta - self.settings.tracking + 1e-12,
            "must satisfy 0 ≤ δ_m ≤ δ − d (6.30)",
        )?;
        for (field, g) in [
            ("gains.gamma_e", self.settings.gains.gamma_e),
            ("gains.gamma_b", self.settings.gains.gamma_b),
            ("gains.gamma_d", self.settings.gains.gamma_d),
            ("track_gain", self.settings.track_gain),
        ] {
            positive(field, g)?;
        }
        require(
            "freeze_distance",
            self.settings.freeze_distance,
            self.settings.freeze_distance > 0.0
                && self.settings.freeze_distance < self.settings.tracking,
            "must satisfy 0 < freeze_distance < d (Proposition 3: ε_a ≪ ε̄_a)",
        )?;
        non_negative("readmit_above", self.settings.readmit_above)?;
        require(
            "kappa",
            self.settings.kappa,
            self.settings.kappa > 0.0 && self.settings.kappa < 1.0,
            "SPC needs 0 < κ < 1 (6.43)",
        )?;
        require(
            "energy_margin",
            self.settings.energy_margin,
            self.settings.energy_margin >= 0.0 && self.settings.energy_margin < self.settings.e_nom,
            "must be in [0, e_nom)",
        )?;
        self.settings.smoothing.validate()?;
        self.settings.policy.validate()?;
        match &self.settings.robot {
            RobotModel::SingleIntegrator { power } => power.validate()?,
            RobotModel::Unicycle { power, reserve } => {
                power.validate()?;
                reserve.validate()?;
            }
        }
        Ok(self
            .settings
            .robot
            .linear()
            .check_return(self.settings.v_r, self.u_max)?)
    }
}

impl ReturnPolicy {
    pub fn validate(&self) -> Result<(), HomingError> {
        match *self {
            Self::EsCbf => Ok(()),
            Self::Threshold { tau } => {
                require("tau", tau, tau > 0.0 && tau < 1.0, "must be in (0, 1)")?;
                Ok(())
            }
        }
    }
}
