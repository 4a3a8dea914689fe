//! FW2's configuration: the robot model, the gains, the return policy and the parameters, validated.

use super::*;

/// Why the parameters were refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HomingError {
    #[error(transparent)]
    Power(#[from] PowerError),
    #[error(transparent)]
    Path(#[from] PathError),
    #[error("`{field}` = {value}: {reason}")]
    Invalid {
        field: &'static str,
        value: f64,
        reason: &'static str,
    },
}

pub(super) fn check(
    field: &'static str,
    value: f64,
    ok: bool,
    reason: &'static str,
) -> Result<(), HomingError> {
    if value.is_finite() && ok {
        Ok(())
    } else {
        Err(HomingError::Invalid {
            field,
            value,
            reason,
        })
    }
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

/// Everything FW2 needs to know, validated by [`HomingParams::validate`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HomingParams {
    /// J, the energy budget `E_nom`.
    pub e_nom: f64,
    /// m/s, the return speed `v_r`.
    pub v_r: f64,
    /// m/s, the speed limit `u_max`.
    pub u_max: f64,
    /// The station centre (the path's last waypoint) and its radius `δ`.
    pub station: ChargingStation,
    /// m, the tracking distance `d`, `0 < d < δ` (6.19).
    pub tracking: f64,
    /// m, `δ_m ≤ δ − d` (6.30); `None` takes `δ − d − lag_slack`.
    pub delta_m: Option<f64>,
    /// m, how far beyond `d` the robot may lag the reference and still arrive inside its
    /// budget: a unicycle turning at its rate limit falls behind by a few decimetres, which
    /// Proposition 2 does not allow for. Costs `(P(v_r)/v_r) lag_slack` joules per return.
    pub lag_slack: f64,
    pub gains: HomingGains,
    /// 1/s, `k_w` of (6.37): how fast the first waypoint follows the robot.
    pub track_gain: f64,
    /// m, the path freezes once the reference is this far along it: `ε_a = this / L` (6.38).
    /// Must be well below `d` (Proposition 3).
    pub freeze_distance: f64,
    /// `κ` of SPC (6.43).
    pub kappa: f64,
    /// J, kept back from `E_nom`: the CBF condition holds in continuous time, but between
    /// samples the robot draws up to `P dt` before the next correction.
    pub energy_margin: f64,
    pub smoothing: Smoothing,
    pub robot: RobotModel,
    /// The nominal command once the path is frozen (the robot is on its way home).
    pub return_nominal: ReturnNominal,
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

impl Default for HomingParams {
    fn default() -> Self {
        Self {
            e_nom: 12_000.0,
            v_r: 0.5,
            u_max: 1.0,
            station: ChargingStation {
                center: Vec2::zeros(),
                radius: 1.0,
            },
            tracking: 0.5,
            delta_m: None,
            lag_slack: 0.3,
            gains: HomingGains::default(),
            track_gain: 10.0,
            freeze_distance: 0.05,
            kappa: 0.9,
            energy_margin: 10.0,
            smoothing: Smoothing::default(),
            robot: RobotModel::default(),
            return_nominal: ReturnNominal::default(),
        }
    }
}

impl HomingParams {
    /// `δ_m`, m.
    pub fn delta_m(&self) -> f64 {
        self.delta_m.unwrap_or(self.station.radius - self.tracking)
    }

    /// Refuse what would break the guarantee; report Lemma 12's margins.
    pub fn validate(&self) -> Result<ReturnStability, HomingError> {
        check("e_nom", self.e_nom, self.e_nom > 0.0, "must be positive")?;
        let delta = self.station.radius;
        check("station.radius", delta, delta > 0.0, "must be positive")?;
        check(
            "station.center.x",
            self.station.center.x,
            true,
            "must be finite",
        )?;
        check(
            "station.center.y",
            self.station.center.y,
            true,
            "must be finite",
        )?;
        check(
            "tracking",
            self.tracking,
            self.tracking > 0.0 && self.tracking < delta,
            "the tracking distance d must satisfy 0 < d < δ (6.19)",
        )?;
        check(
            "lag_slack",
            self.lag_slack,
            self.lag_slack >= 0.0,
            "must be non-negative",
        )?;
        let dm = self.delta_m();
        check(
            "delta_m",
            dm,
            dm >= 0.0 && dm <= delta - self.tracking + 1e-12,
            "must satisfy 0 ≤ δ_m ≤ δ − d (6.30)",
        )?;
        for (field, g) in [
            ("gains.gamma_e", self.gains.gamma_e),
            ("gains.gamma_b", self.gains.gamma_b),
            ("gains.gamma_d", self.gains.gamma_d),
            ("track_gain", self.track_gain),
        ] {
            check(field, g, g > 0.0, "must be positive")?;
        }
        check(
            "freeze_distance",
            self.freeze_distance,
            self.freeze_distance > 0.0 && self.freeze_distance < self.tracking,
            "must satisfy 0 < freeze_distance < d (Proposition 3: ε_a ≪ ε̄_a)",
        )?;
        check(
            "kappa",
            self.kappa,
            self.kappa > 0.0 && self.kappa < 1.0,
            "SPC needs 0 < κ < 1 (6.43)",
        )?;
        check(
            "energy_margin",
            self.energy_margin,
            self.energy_margin >= 0.0 && self.energy_margin < self.e_nom,
            "must be in [0, e_nom)",
        )?;
        self.smoothing.validate()?;
        match &self.robot {
            RobotModel::SingleIntegrator { power } => power.validate()?,
            RobotModel::Unicycle { power, reserve } => {
                power.validate()?;
                reserve.validate()?;
            }
        }
        Ok(self.robot.linear().check_return(self.v_r, self.u_max)?)
    }
}

impl ReturnPolicy {
    pub fn validate(&self) -> Result<(), HomingError> {
        match *self {
            Self::EsCbf => Ok(()),
            Self::Threshold { tau } => {
                check("tau", tau, tau > 0.0 && tau < 1.0, "must be in (0, 1)")
            }
        }
    }
}
