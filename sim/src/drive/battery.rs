//! The two-capacitor battery (A.7) with Table A.2, driven by the motors' total current, and
//! its modal form (A.15)–(A.18).
//!
//! A bulk capacitor `C_b` behind `R_e` and a surface capacitor `C_c` behind `R_c` share a
//! node; the terminal sits `R_t` beyond it. `I_t` (A) is drawn out of the terminal.

use std::f64::consts::SQRT_2;

use nalgebra::{Matrix2, RowVector2, Vector2};
use serde::Serialize;

use super::DriveError;

/// F, surface capacitance `C_c` (Table A.2).
pub const TABLE_A2_C_C: f64 = 40.74;
/// F, bulk capacitance `C_b` (Table A.2).
pub const TABLE_A2_C_B: f64 = 820.0;
/// Ω, surface-branch resistance `R_c` (Table A.2).
pub const TABLE_A2_R_C: f64 = 0.0004;
/// Ω, bulk-branch resistance `R_e` (Table A.2).
pub const TABLE_A2_R_E: f64 = 0.0011;
/// Ω, terminal resistance `R_t` (Table A.2).
pub const TABLE_A2_R_T: f64 = 0.0012;
/// V, both capacitors' voltage at the start (chosen): the full 2S pack of the thesis's
/// chapter-5 tables (`V0` = 8.1 V); equal, so no charge moves between them at rest.
pub const CHOSEN_INITIAL_VOLTAGE: f64 = 8.1;

/// The parameters of (A.7).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TwoCapacitorParams {
    /// F, surface capacitance `C_c`.
    pub c_c: f64,
    /// F, bulk capacitance `C_b`.
    pub c_b: f64,
    /// Ω, `R_c`.
    pub r_c: f64,
    /// Ω, `R_e`.
    pub r_e: f64,
    /// Ω, `R_t`.
    pub r_t: f64,
}

impl TwoCapacitorParams {
    /// Table A.2.
    pub const TABLE_A2: Self = Self {
        c_c: TABLE_A2_C_C,
        c_b: TABLE_A2_C_B,
        r_c: TABLE_A2_R_C,
        r_e: TABLE_A2_R_E,
        r_t: TABLE_A2_R_T,
    };

    /// Every parameter finite and positive.
    pub fn validate(&self) -> Result<(), DriveError> {
        for (name, value) in [
            ("c_c", self.c_c),
            ("c_b", self.c_b),
            ("r_c", self.r_c),
            ("r_e", self.r_e),
            ("r_t", self.r_t),
        ] {
            homeward_common::check::positive(name, value)?;
        }
        Ok(())
    }

    /// 1/s, the system matrix `A_v` of (A.7).
    pub fn a_v(&self) -> Matrix2<f64> {
        let k = 1.0 / (self.r_e + self.r_c);
        Matrix2::new(-k / self.c_b, k / self.c_b, k / self.c_c, -k / self.c_c)
    }

    /// V/(A·s), the input vector `B_v` of (A.7).
    pub fn b_v(&self) -> Vector2<f64> {
        let sum = self.r_e + self.r_c;
        Vector2::new(
            -self.r_c / (self.c_b * sum),
            -1.0 / self.c_c + self.r_c / (self.c_c * sum),
        )
    }

    /// The output row `C_v` of (A.7) (its entries add up to 1).
    pub fn c_v(&self) -> RowVector2<f64> {
        let sum = self.r_e + self.r_c;
        RowVector2::new(self.r_c / sum, self.r_e / sum)
    }

    /// Ω, the feed-through `D_v`: the terminal sags by `R_t` plus the two branch resistances in
    /// parallel, `D_v = −(R_t + R_e R_c/(R_e + R_c))`. (A.7) prints `R_t − R_e R_c/(R_e + R_c)`,
    /// which would make the voltage rise with the current its state equations drain; this
    /// follows the circuit those state equations come from.
    pub fn d_v(&self) -> f64 {
        -(self.r_t + self.r_e * self.r_c / (self.r_e + self.r_c))
    }

    /// 1/s, the non-zero eigenvalue `λ = −(1/C_b + 1/C_c)/(R_e + R_c)` of `A_v` (A.15).
    pub fn lambda(&self) -> f64 {
        -(1.0 / self.c_b + 1.0 / self.c_c) / (self.r_e + self.r_c)
    }

    /// `γ = √(1 + (C_c/C_b)²)` of (A.15).
    pub fn gamma(&self) -> f64 {
        (1.0 + (self.c_c / self.c_b).powi(2)).sqrt()
    }

    /// The modal transform `𝒯` of (A.15): unit eigenvectors of `A_v` for 0 and `λ`.
    pub fn modal_transform(&self) -> Matrix2<f64> {
        let g = self.gamma();
        Matrix2::new(
            1.0 / SQRT_2,
            -self.c_c / (g * self.c_b),
            1.0 / SQRT_2,
            1.0 / g,
        )
    }

    /// V/(A·s), `ż₁` per ampere of `I_t`, as (A.15)'s line for the zero mode writes it:
    /// `(√2 γ C_b/(C_c + C_b)) (B_v1/γ + C_c B_v2/(γ C_b))`; it equals `−√2/(C_b + C_c)`.
    pub fn z1_rate_per_amp(&self) -> f64 {
        let g = self.gamma();
        let b = self.b_v();
        SQRT_2 * g * self.c_b / (self.c_c + self.c_b) * (b.x / g + self.c_c * b.y / (g * self.c_b))
    }

    /// V/s, `ż₁` of (A.16) for a robot in steady straight motion at the current limit
    /// `i_max` (A): both motors at `I_max/√2`, so `I_t = √2 I_max`.
    pub fn z1_rate_at_limit(&self, i_max: f64) -> f64 {
        self.z1_rate_per_amp() * SQRT_2 * i_max
    }

    /// V/(A·s), `k_e` exactly as (A.18) prints it, `2√2 γ C_b/(C_c + C_b) (B_v1/γ + C_c B_v2/(γ
    /// C_b))` (per ampere of `I_max`): twice [`Self::output_rate_per_limit_amp`], because
    /// (A.17) takes the zero mode's output weight as `√2` where `C_v 𝒯` gives `1/√2`.
    pub fn k_e_as_printed(&self) -> f64 {
        SQRT_2 * self.z1_rate_at_limit(1.0)
    }

    /// V/(A·s), the dominant mode's output rate per ampere of `I_max`: `V̇_o = ż₁/√2`
    /// (A.17 with `C_v 𝒯` column 1 `= 1/√2`), i.e. `−√2/(C_b + C_c)`.
    pub fn output_rate_per_limit_amp(&self) -> f64 {
        self.z1_rate_at_limit(1.0) / SQRT_2
    }
}

/// The battery's state `V_b = (V_Cb, V_Cc)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BatteryState {
    /// V, bulk capacitor voltage.
    pub v_cb: f64,
    /// V, surface capacitor voltage.
    pub v_cc: f64,
}

impl BatteryState {
    /// Both capacitors at `volts` (V).
    pub fn charged(volts: f64) -> Self {
        Self {
            v_cb: volts,
            v_cc: volts,
        }
    }

    pub fn vector(&self) -> Vector2<f64> {
        Vector2::new(self.v_cb, self.v_cc)
    }

    pub fn from_vector(v: &Vector2<f64>) -> Self {
        Self {
            v_cb: v.x,
            v_cc: v.y,
        }
    }

    /// V/s, `V̇_b = A_v V_b + B_v I_t` (A.7) for a drawn current `i_t` (A).
    pub fn rates(&self, p: &TwoCapacitorParams, i_t: f64) -> Vector2<f64> {
        p.a_v() * self.vector() + p.b_v() * i_t
    }

    /// V, terminal voltage `V_o = C_v V_b + D_v I_t` (A.7).
    pub fn output_voltage(&self, p: &TwoCapacitorParams, i_t: f64) -> f64 {
        (p.c_v() * self.vector())[0] + p.d_v() * i_t
    }

    /// V, the modal coordinates `z = 𝒯⁻¹ V_b` (A.15); `None` if `𝒯` is singular.
    pub fn modal(&self, p: &TwoCapacitorParams) -> Option<Vector2<f64>> {
        Some(p.modal_transform().try_inverse()? * self.vector())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: TwoCapacitorParams = TwoCapacitorParams::TABLE_A2;

    #[test]
    fn system_matrix_has_a_zero_and_the_lambda_of_a15() {
        let a = P.a_v();
        let eig = a.eigenvalues().expect("2x2 real eigenvalues");
        let (hi, lo) = (eig.max(), eig.min());
        assert!(hi.abs() < 1e-12, "zero eigenvalue: {eig:?}");
        assert!(((lo - P.lambda()) / P.lambda()).abs() < 1e-12, "{eig:?}");
        assert!((P.lambda() - (-17.177)).abs() < 1e-3, "{}", P.lambda());
        // 𝒯's columns are unit eigenvectors for 0 and λ.
        let t = P.modal_transform();
        let modal = t.try_inverse().expect("invertible") * a * t;
        assert!(modal[(0, 0)].abs() < 1e-12 && modal[(0, 1)].abs() < 1e-12);
        assert!(modal[(1, 0)].abs() < 1e-12);
        assert!(((modal[(1, 1)] - P.lambda()) / P.lambda()).abs() < 1e-12);
        assert!((t.column(0).norm() - 1.0).abs() < 1e-12);
        assert!((t.column(1).norm() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn the_current_drains_the_total_charge() {
        // C_b V̇_Cb + C_c V̇_Cc = −I_t: what leaves the terminal leaves the capacitors.
        let b = P.b_v();
        assert!((P.c_b * b.x + P.c_c * b.y + 1.0).abs() < 1e-12);
        assert!((P.z1_rate_per_amp() + SQRT_2 / (P.c_b + P.c_c)).abs() < 1e-15);
        assert!((P.c_v().sum() - 1.0).abs() < 1e-15);
    }

    #[test]
    fn the_terminal_sags_under_load() {
        let full = BatteryState::charged(8.1);
        assert!((full.output_voltage(&P, 0.0) - 8.1).abs() < 1e-12);
        assert!(full.output_voltage(&P, 1.0) < 8.1);
        assert!(full.rates(&P, 0.0).norm() == 0.0);
    }
}
