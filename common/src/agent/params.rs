//! What an agent is configured with: the gains of the barriers and the QP, the robot's and
//! the fleet's parameters, their validation, and the errors the step refuses with.

use super::arrival_voltage;
use crate::battery::TABLE_5_1;
use crate::battery::{BatteryError, ExponentialBattery};
use crate::cbf::{CbfError, ChargingStation, DrainBound};
use crate::check::{finite, non_negative, positive, ValueError};
use crate::Vec2;
use serde::{Deserialize, Serialize};

/// Gains of the barrier conditions and the QP ((5.15), (5.27), (5.30), (5.33)).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Gains {
    /// 1/s, `α(h_s) = β_s h_s` (5.15). Larger: arrive closer to `V_m` (Lemma 8), so the arrival
    /// time (5.20) the fleet coordinates on is met more precisely. Default 0.5 (at 0.1 the
    /// random-walk campaigns arrived up to 6 s off their `T_a` and broke `δ_t` by 5 %).
    pub beta_s: f64,
    /// 1/s, `α(h_c) = β_c h_c` (5.27), shared by the ε-set rows (5.33). Default 0.05.
    pub beta_c: f64,
    /// 1/s, `α(h_L) = β_L h_L` (5.30), also for `h_U`; used when coordination is relaxed.
    /// Default 0.05.
    pub beta_l: f64,
    /// Scale of `h_L` and `h_U` (5.28), dimensionless. Default 1.
    pub k_p: f64,
    /// Width of the almost-active set `I_ε` (5.33), in units of `h`. Default 0.05.
    pub epsilon: f64,
    /// Weight `w_η` of `η²` in the objective (5.33). Default 1.
    pub w_eta: f64,
}

impl Default for Gains {
    fn default() -> Self {
        Self {
            beta_s: 0.5,
            beta_c: 0.05,
            beta_l: 0.05,
            k_p: 1.0,
            epsilon: 0.05,
            w_eta: 1.0,
        }
    }
}

/// Everything the step needs to know about the robot and the fleet's agreement.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentParams {
    /// The robot's (conservative) discharge model.
    pub battery: ExponentialBattery,
    /// V, lowest admissible voltage on arrival, `V_lb`.
    pub v_lb: f64,
    /// V, kept between `V_lb` and the lowest `V_m` the robot targets: `h_L` and the jump on
    /// entry use `V_lb + v_lb_margin`. It absorbs what the continuous-time guarantee does not
    /// see: the discharge during the control period in which the robot crosses into the
    /// region (≈ k_e·k_b·dt, 4e-5 V at 10 Hz for Table 5.1) and voltage-measurement noise.
    pub v_lb_margin: f64,
    /// V, upper guard on `V_m` (`h_U`); below `V0`. From config or the station's `V̄_m`.
    pub v_m_max: f64,
    /// s, desired separation of consecutive arrivals `δ_t`.
    pub delta_t: f64,
    pub station: ChargingStation,
    /// m/s, return speed `v_r` of `Γ` (5.8).
    pub v_r: f64,
    /// m/s, the robot's speed limit; `None` for an unconstrained single integrator.
    pub u_max: Option<f64>,
    pub gains: Gains,
    /// s, `|T_ai − T_aj|` below this is a tie, broken by robot id (Remark 4).
    pub tie_floor: f64,
    /// V, the charge is complete once `V ≥ V0 − charged_tolerance`.
    pub charged_tolerance: f64,
    /// A second energy row `h_d` (A.18) for packs that drain with their current rather than
    /// as (5.6) says; `None` (the thesis): the model's row alone.
    pub drain_bound: Option<DrainBound>,
}

/// Why a configuration or an input was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StepError {
    #[error(transparent)]
    Battery(#[from] BatteryError),
    #[error(transparent)]
    Barrier(#[from] CbfError),
    #[error(transparent)]
    Value(#[from] ValueError),
    #[error("`{name}` = {value} must lie in [{lo}, {hi}]")]
    OutOfRange {
        name: &'static str,
        value: f64,
        lo: f64,
        hi: f64,
    },
    #[error("`v_m_max` = {v_m_max} V must lie in (v_lb, v0) = ({v_lb}, {v0})")]
    UpperGuard { v_m_max: f64, v_lb: f64, v0: f64 },
    #[error("`u_max` = {u_max} m/s is below the return speed `v_r` = {v_r} m/s: the straight return (Theorem 4) must be within the speed limit")]
    ReturnTooFast { v_r: f64, u_max: f64 },
    #[error("peer `{peer}` has a non-finite arrival time")]
    PeerNotFinite { peer: String },
}

impl AgentParams {
    /// Check every parameter; the error names the first bad one.
    pub fn validate(&self) -> Result<(), StepError> {
        self.battery.check_lower_bound(self.v_lb)?;
        non_negative("v_lb_margin", self.v_lb_margin)?;
        finite("v_m_max", self.v_m_max)?;
        let base = self.v_lb + self.v_lb_margin;
        if !(self.v_m_max > base && self.v_m_max < self.battery.v0()) {
            return Err(StepError::UpperGuard {
                v_m_max: self.v_m_max,
                v_lb: base,
                v0: self.battery.v0(),
            });
        }
        if let Some(d) = self.drain_bound {
            d.validate()?;
            // The sag raises the floor of V_m; it must leave V_m room below v_m_max.
            let room = self.v_m_max - base;
            if d.sag >= room {
                return Err(StepError::OutOfRange {
                    name: "drain_bound.sag",
                    value: d.sag,
                    lo: 0.0,
                    hi: room,
                });
            }
        }
        positive("delta_t", self.delta_t)?;
        positive("v_r", self.v_r)?;
        if let Some(u_max) = self.u_max {
            positive("u_max", u_max)?;
            if u_max < self.v_r {
                return Err(StepError::ReturnTooFast {
                    v_r: self.v_r,
                    u_max,
                });
            }
        }
        ChargingStation::new(self.station.center, self.station.radius)?;
        let g = &self.gains;
        positive("gains.beta_s", g.beta_s)?;
        positive("gains.beta_c", g.beta_c)?;
        positive("gains.beta_l", g.beta_l)?;
        positive("gains.k_p", g.k_p)?;
        positive("gains.epsilon", g.epsilon)?;
        positive("gains.w_eta", g.w_eta)?;
        positive("tie_floor", self.tie_floor)?;
        positive("charged_tolerance", self.charged_tolerance)?;
        Ok(())
    }

    /// The lowest `V_m` the robot targets, `V_lb + v_lb_margin`, plus the drain bound's `sag`
    /// when one is set: `h_d` brings the robot in at `V_m`, so the sag it may still lose on
    /// the way (the terminal sag, the body's lag) is kept below `V_m`, where the arrival time
    /// (5.20) the fleet coordinates on does not see it.
    pub fn v_m_floor(&self) -> f64 {
        self.v_lb + self.v_lb_margin + self.drain_bound.map_or(0.0, |d| d.sag)
    }

    /// m/s, the speed of the straight-return fallback: the speed limit, or `v_r` without one.
    pub fn fallback_speed(&self) -> f64 {
        self.u_max.unwrap_or(self.v_r)
    }

    /// V, the model's voltage on reaching the region's edge from distance `d` on the straight
    /// return at `speed`: (5.6) over `(D − δ)/speed`.
    pub fn arrival_voltage(&self, voltage: f64, d: f64, speed: f64) -> f64 {
        arrival_voltage(&self.battery, self, voltage, d, speed)
    }

    /// V, [`Self::arrival_voltage`] at [`Self::fallback_speed`]: what the fallback delivers.
    pub fn straight_arrival_voltage(&self, voltage: f64, d: f64) -> f64 {
        self.arrival_voltage(voltage, d, self.fallback_speed())
    }

    /// Initial `V_m` for robot `k` of `n` (Remark 4: distinct per robot), scheduled so that
    /// robots starting with a full battery first arrive `(T(V0, V_lb) + T_ch)/n` apart — the
    /// spacing `δ_t,cr` of Proposition 1 (5.38), which also leaves `δ_t,cr` between the last
    /// robot's first arrival and the first robot's second (the terminal separation `δ_s`).
    /// Robot 0 arrives first. The top `V_m` is capped below `v_m_max` (then the spacing shrinks).
    pub fn initial_v_m(&self, k: usize, n: usize, t_ch: f64) -> f64 {
        let floor = self.v_m_floor();
        if n <= 1 {
            return floor;
        }
        let top = self.v_m_max - 0.02 * (self.v_m_max - floor);
        let t_full = self.battery.full_discharge_time(floor);
        let max_advance = t_full - self.battery.full_discharge_time(top);
        let spacing = ((t_full + t_ch.max(0.0)) / n as f64).min(max_advance / (n - 1) as f64);
        let k = k.min(n - 1);
        self.battery
            .v_m_for_advance(floor, (n - 1 - k) as f64 * spacing)
    }

    /// Initial `V_m` spread evenly (in volts) over `[V_lb, V_m,max]`, highest for index 0: the
    /// simplest distinct choice of Remark 4. Its arrival gaps are uneven (`T_a` is logarithmic
    /// in `V_m`), so coordination has to repair the first cycle; prefer [`Self::initial_v_m`].
    pub fn initial_v_m_spread(&self, k: usize, n: usize) -> f64 {
        let span = self.v_m_max - self.v_m_floor();
        // Keep clear of both guards so that h_L and h_U start strictly positive.
        let top = self.v_m_max - 0.05 * span;
        let bottom = self.v_m_floor() + 0.05 * span;
        if n <= 1 {
            return bottom;
        }
        top - (top - bottom) * k as f64 / (n - 1) as f64
    }
}

/// The Table 5.1 robot at the centre of the thesis's 6 m × 6 m arena, with default gains:
/// a ready-made parameter set for examples, tests and the simulator's built-in scenarios.
pub fn table_5_1_params(delta_t: f64) -> AgentParams {
    let battery = TABLE_5_1.battery();
    AgentParams {
        battery,
        v_lb: TABLE_5_1.v_lb,
        v_lb_margin: 1e-3,
        v_m_max: 7.95,
        delta_t,
        station: ChargingStation {
            center: Vec2::zeros(),
            radius: 0.3,
        },
        v_r: 0.1,
        u_max: Some(0.3),
        gains: Gains::default(),
        tie_floor: 1e-3,
        charged_tolerance: 1e-3,
        drain_bound: None,
    }
}
