//! The differential-drive robot with motor dynamics, (A.1)–(A.6), and its wheel-speed loop.
//!
//! Wheel 1 is the right wheel: (A.2) gives it `v + bω`, so a left turn (ω > 0) spins it faster,
//! and the heading obeys `θ̇ = c (η₁ − η₂)` with `c = r/(2b)` (the ratio S encodes).

use nalgebra::{Matrix2, Matrix4, Matrix4x2, SVector, Vector2};
use serde::Serialize;

use super::DriveError;

/// Ω, motor armature resistance `R` (Table A.1).
pub const TABLE_A1_R: f64 = 20.0;
/// N·m/A, motor torque constant `K_t` (Table A.1).
pub const TABLE_A1_K_T: f64 = 0.88;
/// V·s/rad, motor back-EMF constant `K_w` (Table A.1).
pub const TABLE_A1_K_W: f64 = 0.88;
/// kg·m², motor armature inertia `I_s` (Table A.1, which prints the unit as kg/m²).
pub const TABLE_A1_I_S: f64 = 0.0713;
/// m, distance `b` from each wheel to the centre line (Table A.1).
pub const TABLE_A1_B: f64 = 0.165;
/// `c = r/(2b)`, dimensionless (Table A.1, which prints the unit as m).
pub const TABLE_A1_C: f64 = 0.8684;
/// kg, mass `m_c` of the robot without wheels and motors (Table A.1).
pub const TABLE_A1_M_C: f64 = 6.04;
/// kg, mass `m_w` of one wheel with its motor (Table A.1).
pub const TABLE_A1_M_W: f64 = 1.48;
/// kg·m², the robot's moment of inertia `I_c` about its vertical axis (Table A.1).
pub const TABLE_A1_I_C: f64 = 0.537;
/// kg·m², moment of inertia `I_w` of a wheel and its motor about the motor axis (Table A.1).
pub const TABLE_A1_I_W: f64 = 0.0023;

/// H, armature inductance `L` (chosen): an iron-core gearmotor with a 20 Ω armature; it puts
/// the electrical time constant `L/R` at 0.5 ms, far below the ~0.3 s of the wheel-speed loop.
pub const CHOSEN_INDUCTANCE: f64 = 0.01;
/// N·m·s/rad, viscous friction `ν` at each wheel (chosen): cruising at 0.8 m/s (the rounded
/// square's edge speed) then takes about 0.16 A and 5.6 V per motor, within a 2S pack.
pub const CHOSEN_VISCOUS_FRICTION: f64 = 0.05;
/// V·s/rad, wheel-speed gain `K_p` of (A.4) (chosen): the proportional loop's droop
/// `K_t/(νΓ)` is then 0.95 and its time constants 0.24 s (speed) and 0.48 s (turning).
pub const CHOSEN_K_P: f64 = 40.0;
/// m, offset `d` of the centre of mass ahead of the axle (chosen): a small forward offset, as
/// on most two-wheel bases with a caster; with `C = 0` it only enters through `M Ṡ η`.
pub const CHOSEN_COM_OFFSET: f64 = 0.05;

/// The parameters of (A.1)–(A.5).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DriveParams {
    /// Ω, armature resistance `R`.
    pub resistance: f64,
    /// H, armature inductance `L`.
    pub inductance: f64,
    /// N·m/A, torque constant `K_t`.
    pub k_t: f64,
    /// V·s/rad, back-EMF constant `K_w`.
    pub k_w: f64,
    /// kg·m², armature inertia `I_s`.
    pub i_s: f64,
    /// m, half the wheel track `b`.
    pub b: f64,
    /// `c = r/(2b)`, dimensionless.
    pub c: f64,
    /// kg, body mass `m_c`.
    pub m_c: f64,
    /// kg, mass of one wheel with its motor `m_w`.
    pub m_w: f64,
    /// kg·m², yaw inertia `I_c`.
    pub i_c: f64,
    /// kg·m², wheel inertia `I_w`.
    pub i_w: f64,
    /// N·m·s/rad, viscous friction `ν`.
    pub viscous: f64,
    /// V·s/rad, proportional wheel-speed gain `K_p` (A.4).
    pub k_p: f64,
    /// m, centre-of-mass offset `d`.
    pub com_offset: f64,
}

impl DriveParams {
    /// Table A.1 with the chosen `L`, `ν`, `K_p`, `d`.
    pub const APPENDIX_A: Self = Self {
        resistance: TABLE_A1_R,
        inductance: CHOSEN_INDUCTANCE,
        k_t: TABLE_A1_K_T,
        k_w: TABLE_A1_K_W,
        i_s: TABLE_A1_I_S,
        b: TABLE_A1_B,
        c: TABLE_A1_C,
        m_c: TABLE_A1_M_C,
        m_w: TABLE_A1_M_W,
        i_c: TABLE_A1_I_C,
        i_w: TABLE_A1_I_W,
        viscous: CHOSEN_VISCOUS_FRICTION,
        k_p: CHOSEN_K_P,
        com_offset: CHOSEN_COM_OFFSET,
    };

    /// Every parameter finite and positive (`d` may be zero).
    pub fn validate(&self) -> Result<(), DriveError> {
        let positive = [
            ("resistance", self.resistance),
            ("inductance", self.inductance),
            ("k_t", self.k_t),
            ("k_w", self.k_w),
            ("i_s", self.i_s),
            ("b", self.b),
            ("c", self.c),
            ("m_c", self.m_c),
            ("m_w", self.m_w),
            ("i_c", self.i_c),
            ("i_w", self.i_w),
            ("viscous", self.viscous),
            ("k_p", self.k_p),
        ];
        for (name, value) in positive {
            homeward_common::check::positive(name, value)?;
        }
        homeward_common::check::non_negative("com_offset", self.com_offset)?;
        Ok(())
    }

    /// m, wheel radius `r = 2bc` (from Table A.1's `c = r/(2b)`).
    pub fn wheel_radius(&self) -> f64 {
        2.0 * self.b * self.c
    }

    /// kg, total mass `m = m_c + 2 m_w`.
    pub fn mass(&self) -> f64 {
        self.m_c + 2.0 * self.m_w
    }

    /// s, electrical time constant `L/R`.
    pub fn electrical_time_constant(&self) -> f64 {
        self.inductance / self.resistance
    }

    /// The constraint matrix `S(θ)` of (A.1): `q̇ = S η` for `q = (x₁, x₂, φ₁, φ₂)`.
    pub fn s(&self, theta: f64) -> Matrix4x2<f64> {
        let cb = self.c * self.b;
        let (sin, cos) = theta.sin_cos();
        Matrix4x2::new(cb * cos, cb * cos, cb * sin, cb * sin, 1.0, 0.0, 0.0, 1.0)
    }

    /// `Ṡ = θ̇ ∂S/∂θ`.
    pub fn s_dot(&self, theta: f64, theta_dot: f64) -> Matrix4x2<f64> {
        let k = self.c * self.b * theta_dot;
        let (sin, cos) = theta.sin_cos();
        Matrix4x2::new(-k * sin, -k * sin, k * cos, k * cos, 0.0, 0.0, 0.0, 0.0)
    }

    /// The inertia matrix `M(q)` of (A.1). The thesis prints the wheel-angle entries as
    /// `I_c² + I_w + I_s` and `−I_c²`; dimensionally that is `I_c c²` (the yaw inertia seen
    /// through `θ = c (φ₁ − φ₂)`), which is what this uses. `α₁ = m_c d sin θ` and
    /// `α₂ = m_c d cos θ` as printed.
    pub fn m(&self, theta: f64) -> Matrix4<f64> {
        let m = self.mass();
        let (sin, cos) = theta.sin_cos();
        let a1 = self.m_c * self.com_offset * sin;
        let a2 = self.m_c * self.com_offset * cos;
        let yaw = self.i_c * self.c * self.c;
        let diag = yaw + self.i_w + self.i_s;
        Matrix4::new(
            m, 0.0, -a1, a1, //
            0.0, m, a2, -a2, //
            -a1, a2, diag, -yaw, //
            a1, -a2, -yaw, diag,
        )
    }

    /// The friction matrix `F = diag(0, 0, ν, ν)` of (A.1).
    pub fn f(&self) -> Matrix4<f64> {
        Matrix4::from_diagonal(&nalgebra::Vector4::new(
            0.0,
            0.0,
            self.viscous,
            self.viscous,
        ))
    }

    /// The torque input matrix `T` of (A.1): the currents act on the wheel angles only.
    pub fn t(&self) -> Matrix4x2<f64> {
        Matrix4x2::new(0.0, 0.0, 0.0, 0.0, self.k_t, 0.0, 0.0, self.k_t)
    }

    /// kg·m², the reduced inertia `SᵀMS` (it does not depend on θ: the `d` terms cancel).
    pub fn reduced_inertia(&self, theta: f64) -> Matrix2<f64> {
        let s = self.s(theta);
        s.transpose() * self.m(theta) * s
    }

    /// rad/s, yaw rate `θ̇ = c (η₁ − η₂)` implied by S.
    pub fn yaw_rate(&self, wheel_speeds: &Vector2<f64>) -> f64 {
        self.c * (wheel_speeds.x - wheel_speeds.y)
    }

    /// rad/(s·A), steady wheel speed per ampere `K_t/ν` (A.9).
    pub fn speed_per_current(&self) -> f64 {
        self.k_t / self.viscous
    }

    /// rad/(s·A), `Γ` of (A.12): the demanded wheel speed per ampere in steady state.
    pub fn gamma(&self) -> f64 {
        (self.k_p + self.k_w) * self.k_t / (self.k_p * self.viscous) + self.resistance / self.k_p
    }

    /// The proportional loop's steady ratio `η̄/η_d = K_t/(νΓ)` (< 1: a P loop droops).
    pub fn droop(&self) -> f64 {
        self.speed_per_current() / self.gamma()
    }

    /// m/s, the speed bound (A.14) `Γ r I_max/√2` on the commanded `‖u‖` for a current
    /// limit `I_max` (A), straight-line steady motion.
    pub fn speed_bound(&self, i_max: f64) -> f64 {
        self.gamma() * self.wheel_radius() * i_max / std::f64::consts::SQRT_2
    }
}

/// The robot's part of the plant state.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct RobotState {
    /// m, the axle centre `(x₁, x₂)`.
    pub position: Vector2<f64>,
    /// rad, heading θ.
    pub heading: f64,
    /// rad, wheel angles `(φ₁, φ₂)`.
    pub wheel_angles: Vector2<f64>,
    /// rad/s, wheel speeds `η`.
    pub wheel_speeds: Vector2<f64>,
    /// A, motor currents `I`.
    pub currents: Vector2<f64>,
}

/// The robot state as one vector, in this order.
pub(super) type RobotVector = SVector<f64, 9>;

impl RobotState {
    /// At rest at `position` (m), heading `heading` (rad).
    pub fn at_rest(position: Vector2<f64>, heading: f64) -> Self {
        Self {
            position,
            heading,
            ..Self::default()
        }
    }

    /// m, the handle point `x + l (cos θ, sin θ)` of (5.44), which follows `u`.
    pub fn handle_point(&self, handle: f64) -> Vector2<f64> {
        self.position + handle * Vector2::new(self.heading.cos(), self.heading.sin())
    }

    /// A, total current `I_t = |I₁| + |I₂|` (A.6).
    pub fn total_current(&self) -> f64 {
        self.currents.abs().sum()
    }

    pub(super) fn to_vector(self) -> RobotVector {
        RobotVector::from_column_slice(&[
            self.position.x,
            self.position.y,
            self.heading,
            self.wheel_angles.x,
            self.wheel_angles.y,
            self.wheel_speeds.x,
            self.wheel_speeds.y,
            self.currents.x,
            self.currents.y,
        ])
    }

    pub(super) fn from_vector(v: &RobotVector) -> Self {
        Self {
            position: Vector2::new(v[0], v[1]),
            heading: v[2],
            wheel_angles: Vector2::new(v[3], v[4]),
            wheel_speeds: Vector2::new(v[5], v[6]),
            currents: Vector2::new(v[7], v[8]),
        }
    }
}

/// rad/s, the wheel speeds `η_d` that (A.2) asks for a single-integrator velocity `u` (m/s)
/// of the handle point at distance `handle` (m): `(1/r) B 𝓡 Rot(θ) u`.
pub fn wheel_speed_demand(
    p: &DriveParams,
    heading: f64,
    handle: f64,
    u: &Vector2<f64>,
) -> Vector2<f64> {
    let (sin, cos) = heading.sin_cos();
    // (5.44): forward speed and yaw rate.
    let v = cos * u.x + sin * u.y;
    let w = (-sin * u.x + cos * u.y) / handle;
    Vector2::new(v + p.b * w, v - p.b * w) / p.wheel_radius()
}

/// V, armature voltages of the proportional loop (A.3)–(A.4): `V = −K_p (η − η_d)`.
pub fn armature_voltage(
    p: &DriveParams,
    wheel_speeds: &Vector2<f64>,
    demand: &Vector2<f64>,
) -> Vector2<f64> {
    -p.k_p * (wheel_speeds - demand)
}

/// The time derivative of the robot state under armature voltages `volts` (V), (A.1) with
/// `C = 0`. Returns `None` if `SᵀMS` is singular (it is not for valid parameters).
pub(super) fn robot_rates(
    p: &DriveParams,
    x: &RobotState,
    volts: &Vector2<f64>,
) -> Option<RobotVector> {
    let theta = x.heading;
    let eta = x.wheel_speeds;
    let theta_dot = p.yaw_rate(&eta);
    let s = p.s(theta);
    let m = p.m(theta);
    let st = s.transpose();
    let inertia = st * m * s;
    // Sᵀ(F S η + M Ṡ η − T I), then η̇ = −(SᵀMS)⁻¹ of it.
    let generalised = p.f() * s * eta + m * p.s_dot(theta, theta_dot) * eta - p.t() * x.currents;
    let eta_dot = -inertia.try_inverse()? * (st * generalised);
    let q_dot = s * eta;
    let i_dot = (-p.k_w * eta - p.resistance * x.currents + volts) / p.inductance;
    Some(RobotVector::from_column_slice(&[
        q_dot[0], q_dot[1], theta_dot, q_dot[2], q_dot[3], eta_dot.x, eta_dot.y, i_dot.x, i_dot.y,
    ]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wheel_radius_and_mass_follow_from_table_a1() {
        let p = DriveParams::APPENDIX_A;
        assert!((p.wheel_radius() - 0.286_572).abs() < 1e-6);
        assert!((p.mass() - 9.0).abs() < 1e-12);
        assert!(p.validate().is_ok());
    }

    #[test]
    fn reduced_inertia_is_symmetric_positive_and_heading_free() {
        let p = DriveParams::APPENDIX_A;
        let a = p.reduced_inertia(0.0);
        for theta in [0.4, 1.9, -2.7] {
            assert!((p.reduced_inertia(theta) - a).norm() < 1e-12);
        }
        assert!((a - a.transpose()).norm() < 1e-15);
        let eig = a.symmetric_eigenvalues();
        assert!(eig.min() > 0.0, "{eig:?}");
    }

    #[test]
    fn demand_turns_a_forward_command_into_equal_wheel_speeds() {
        let p = DriveParams::APPENDIX_A;
        let heading: f64 = 0.7;
        let u = 0.5 * Vector2::new(heading.cos(), heading.sin());
        let d = wheel_speed_demand(&p, heading, 0.1, &u);
        assert!((d.x - d.y).abs() < 1e-12);
        assert!((d.x - 0.5 / p.wheel_radius()).abs() < 1e-12);
        // A sideways command turns left: the right wheel (1) faster.
        let left = Vector2::new(-heading.sin(), heading.cos());
        let d = wheel_speed_demand(&p, heading, 0.1, &left);
        assert!(d.x > 0.0 && d.y < 0.0);
        assert!((p.yaw_rate(&d) - 1.0 / 0.1).abs() < 1e-9);
    }

    #[test]
    fn validation_names_the_bad_parameter() {
        let p = DriveParams {
            viscous: 0.0,
            ..DriveParams::APPENDIX_A
        };
        let err = p
            .validate()
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(err.contains("viscous"), "{err}");
    }
}
