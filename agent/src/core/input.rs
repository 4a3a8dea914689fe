//! Robot I/O is checked like any sensor input: a telemetry sample or a nominal command is
//! used only if it is well-formed, stamped plausibly against the fleet clock (not too old, not
//! from the future, newer than the last one) and physically possible (a voltage the battery
//! can have; telemetry that still changes while the robot is told to move). Everything else
//! is refused with a counted reason, and once the latest good sample is too old the caller
//! applies its loss policy: silence and stale input are the same fault.

use homeward_common::wire::{Nominal, Telemetry};

/// Why a robot input was refused; [`InputReject::as_str`] is the status counter's name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum InputReject {
    /// Not the documented JSON (unknown field, wrong type, trailing bytes, …).
    Malformed,
    /// A NaN or infinite number.
    NonFinite,
    /// A finite but impossible value (negative stamp, speed beyond any robot's, …).
    Invalid,
    /// FW1 telemetry without `voltage`.
    MissingVoltage,
    /// FW2 telemetry without `energy`.
    MissingEnergy,
    /// Stamped longer ago than the timeout.
    TooOld,
    /// Stamped ahead of the fleet clock by more than the allowed skew.
    FromFuture,
    /// Stamped at or before the last accepted sample (a replay, a reordering).
    NotIncreasing,
    /// The same position and voltage, bit for bit, for longer than allowed while the robot
    /// is told to move: a frozen pipeline re-stamping old data.
    Frozen,
    /// A voltage the battery cannot have (at or below `V0 − k_b`, above the plausible maximum):
    /// a unit error (millivolts as volts), a broken sensor.
    ImplausibleVoltage,
}

impl InputReject {
    /// Every reason.
    pub const ALL: [InputReject; 10] = [
        InputReject::Malformed,
        InputReject::NonFinite,
        InputReject::Invalid,
        InputReject::MissingVoltage,
        InputReject::MissingEnergy,
        InputReject::TooOld,
        InputReject::FromFuture,
        InputReject::NotIncreasing,
        InputReject::Frozen,
        InputReject::ImplausibleVoltage,
    ];

    /// The snake_case counter name.
    pub fn as_str(self) -> &'static str {
        match self {
            InputReject::Malformed => "malformed",
            InputReject::NonFinite => "non_finite",
            InputReject::Invalid => "invalid",
            InputReject::MissingVoltage => "missing_voltage",
            InputReject::MissingEnergy => "missing_energy",
            InputReject::TooOld => "too_old",
            InputReject::FromFuture => "from_future",
            InputReject::NotIncreasing => "not_increasing",
            InputReject::Frozen => "frozen",
            InputReject::ImplausibleVoltage => "implausible_voltage",
        }
    }
}

impl From<&homeward_common::wire::WireError> for InputReject {
    fn from(e: &homeward_common::wire::WireError) -> Self {
        use homeward_common::wire::WireError;
        match e {
            WireError::NonFinite { .. } => InputReject::NonFinite,
            WireError::Invalid { .. } => InputReject::Invalid,
            _ => InputReject::Malformed,
        }
    }
}

/// What the framework needs from a telemetry sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Needs {
    /// FW1: a voltage, within `(floor, max]`.
    Voltage { floor: f64, max: f64 },
    /// FW2: an energy.
    Energy,
}

/// The rules, in fleet seconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InputRules {
    /// s, older samples are stale.
    pub max_age: f64,
    /// s, allowed skew into the future.
    pub max_future: f64,
    /// s, identical telemetry while moving is frozen after this long.
    pub frozen_after: f64,
}

/// Checks the stamp of a sample against the fleet clock and the last accepted stamp.
fn check_stamp(
    rules: &InputRules,
    now: f64,
    stamp: f64,
    last: Option<f64>,
) -> Result<(), InputReject> {
    if stamp > now + rules.max_future {
        return Err(InputReject::FromFuture);
    }
    if now - stamp > rules.max_age {
        return Err(InputReject::TooOld);
    }
    if last.is_some_and(|l| stamp <= l) {
        return Err(InputReject::NotIncreasing);
    }
    Ok(())
}

/// The telemetry gate: the latest good sample and what it takes to accept the next.
#[derive(Debug, Clone)]
pub struct TelemetryGate {
    rules: InputRules,
    needs: Needs,
    last: Option<Telemetry>,
    /// s, stamp from which the content has not changed while the robot was told to move.
    unchanged_since: Option<f64>,
}

fn same_reading(a: &Telemetry, b: &Telemetry) -> bool {
    a.position == b.position
        && a.heading == b.heading
        && a.voltage == b.voltage
        && a.energy == b.energy
}

impl TelemetryGate {
    pub fn new(rules: InputRules, needs: Needs) -> Self {
        Self {
            rules,
            needs,
            last: None,
            unchanged_since: None,
        }
    }

    /// Offers a decoded sample at fleet time `now`; `moving` says whether the last command
    /// asked the robot to move. On success the sample is the latest.
    pub fn offer(
        &mut self,
        now: f64,
        t: Telemetry,
        moving: bool,
    ) -> Result<&Telemetry, InputReject> {
        match self.needs {
            Needs::Voltage { floor, max } => match t.voltage {
                None => return Err(InputReject::MissingVoltage),
                Some(v) if !(v > floor && v <= max) => return Err(InputReject::ImplausibleVoltage),
                Some(_) => {}
            },
            Needs::Energy if t.energy.is_none() => return Err(InputReject::MissingEnergy),
            Needs::Energy => {}
        }
        check_stamp(
            &self.rules,
            now,
            t.stamp,
            self.last.as_ref().map(|l| l.stamp),
        )?;
        let unchanged = self.last.as_ref().is_some_and(|l| same_reading(l, &t));
        if unchanged && moving {
            let since = *self.unchanged_since.get_or_insert(t.stamp);
            if t.stamp - since > self.rules.frozen_after {
                return Err(InputReject::Frozen);
            }
        } else {
            self.unchanged_since = None;
        }
        Ok(self.last.insert(t))
    }

    /// The latest accepted sample if it is still fresh at `now`.
    pub fn fresh(&self, now: f64) -> Option<&Telemetry> {
        self.last
            .as_ref()
            .filter(|t| now - t.stamp <= self.rules.max_age)
    }

    /// The latest accepted sample, fresh or not.
    pub fn last(&self) -> Option<&Telemetry> {
        self.last.as_ref()
    }
}

/// The nominal gate: a stale nominal counts as zero (the mission is silent, not the robot).
#[derive(Debug, Clone)]
pub struct NominalGate {
    rules: InputRules,
    last: Option<Nominal>,
}

impl NominalGate {
    pub fn new(rules: InputRules) -> Self {
        Self { rules, last: None }
    }

    /// Offers a decoded nominal at fleet time `now`.
    pub fn offer(&mut self, now: f64, n: Nominal) -> Result<(), InputReject> {
        check_stamp(
            &self.rules,
            now,
            n.stamp,
            self.last.as_ref().map(|l| l.stamp),
        )?;
        self.last = Some(n);
        Ok(())
    }

    /// m/s, the latest nominal if fresh at `now`, else `None`.
    pub fn fresh(&self, now: f64) -> Option<[f64; 2]> {
        self.last
            .as_ref()
            .filter(|n| now - n.stamp <= self.rules.max_age)
            .map(|n| n.u)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use homeward_common::battery::TABLE_5_1;

    const RULES: InputRules = InputRules {
        max_age: 1.0,
        max_future: 0.25,
        frozen_after: 1.0,
    };
    const VOLTAGE: Needs = Needs::Voltage {
        floor: TABLE_5_1.v0 - TABLE_5_1.k_b,
        max: 8.6,
    };

    fn t(stamp: f64, x: f64, v: f64) -> Telemetry {
        Telemetry {
            stamp,
            position: [x, 0.0],
            heading: None,
            voltage: Some(v),
            energy: None,
            power: None,
        }
    }

    #[test]
    fn stamps_are_checked_against_the_fleet_clock() {
        let mut g = TelemetryGate::new(RULES, VOLTAGE);
        assert_eq!(
            g.offer(10.0, t(8.9, 1.0, 8.0), true).err(),
            Some(InputReject::TooOld)
        );
        assert_eq!(
            g.offer(10.0, t(10.3, 1.0, 8.0), true).err(),
            Some(InputReject::FromFuture)
        );
        assert!(g.offer(10.0, t(9.95, 1.0, 8.0), true).is_ok());
        // A verbatim republish and an older sample.
        assert_eq!(
            g.offer(10.1, t(9.95, 1.0, 8.0), true).err(),
            Some(InputReject::NotIncreasing)
        );
        assert_eq!(
            g.offer(10.1, t(9.90, 1.1, 8.0), true).err(),
            Some(InputReject::NotIncreasing)
        );
        assert_eq!(
            g.last().map(|l| l.stamp),
            Some(9.95),
            "refusals leave the state"
        );
        assert!(g.fresh(10.9).is_some());
        assert!(g.fresh(10.96).is_none(), "stale once older than max_age");
    }

    #[test]
    fn a_frozen_pipeline_is_refused_only_while_the_robot_should_move() {
        let mut g = TelemetryGate::new(RULES, VOLTAGE);
        for k in 0..=10 {
            let s = 0.1 * f64::from(k);
            assert!(
                g.offer(s, t(s, 1.0, 8.0), true).is_ok(),
                "within frozen_after at {s}"
            );
        }
        assert_eq!(
            g.offer(1.2, t(1.2, 1.0, 8.0), true).err(),
            Some(InputReject::Frozen)
        );
        // A change clears it.
        assert!(g.offer(1.3, t(1.3, 1.0, 7.999), true).is_ok());
        // Standing still (docked, told to hold): identical readings are fine.
        let mut g = TelemetryGate::new(RULES, VOLTAGE);
        for k in 0..50 {
            let s = 0.1 * f64::from(k);
            assert!(g.offer(s, t(s, 0.0, 7.5), false).is_ok());
        }
    }

    #[test]
    fn voltages_outside_the_plausible_band_are_refused() {
        let mut g = TelemetryGate::new(RULES, VOLTAGE);
        let readings = [
            (7950.0, false),
            (8.61, false),
            (8.6, true),
            (6.91, true),
            (6.9, false),
            (0.0, false),
        ];
        for (k, (v, ok)) in readings.into_iter().enumerate() {
            let s = 1.0 + 0.01 * k as f64;
            let r = g.offer(s, t(s, 0.0, v), false);
            assert_eq!(r.is_ok(), ok, "{v} V");
            if !ok {
                assert_eq!(r.err(), Some(InputReject::ImplausibleVoltage));
            }
        }
        let mut missing = t(2.0, 0.0, 8.0);
        missing.voltage = None;
        missing.energy = Some(10.0);
        assert_eq!(
            g.offer(2.0, missing.clone(), false).err(),
            Some(InputReject::MissingVoltage)
        );
        let mut fw2 = TelemetryGate::new(RULES, Needs::Energy);
        missing.energy = None;
        assert_eq!(
            fw2.offer(2.0, missing, false).err(),
            Some(InputReject::MissingEnergy)
        );
    }

    #[test]
    fn nominals_go_stale_and_must_advance() {
        let mut g = NominalGate::new(RULES);
        let n = |stamp| Nominal {
            stamp,
            u: [0.1, 0.0],
        };
        assert!(g.offer(5.0, n(5.0)).is_ok());
        assert_eq!(g.offer(5.1, n(5.0)), Err(InputReject::NotIncreasing));
        assert_eq!(g.offer(5.1, n(5.5)), Err(InputReject::FromFuture));
        assert_eq!(g.offer(7.0, n(5.5)), Err(InputReject::TooOld));
        assert_eq!(g.fresh(5.9), Some([0.1, 0.0]));
        assert_eq!(g.fresh(6.1), None);
    }
}
