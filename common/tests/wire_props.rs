//! Property tests of the wire codecs: round trips, strict decoding, and no panics on arbitrary
//! or mutated input.

use homeward_common::ids::RobotId;
use homeward_common::wire::{
    decode, decode_json, encode, encode_into, encode_json, from_json, to_json, try_encode,
    Discharge, Estimate, Phase, Telemetry, WireError, ESTIMATE_SCHEMA_VERSION,
};
use proptest::prelude::*;

fn robot_id() -> impl Strategy<Value = RobotId> {
    "[A-Za-z0-9][A-Za-z0-9._-]{0,63}".prop_map(|s| RobotId::new(s).expect("regex yields valid ids"))
}

fn phase() -> impl Strategy<Value = Phase> {
    prop_oneof![
        Just(Phase::Mission),
        Just(Phase::Returning),
        Just(Phase::Charging)
    ]
}

fn discharge() -> impl Strategy<Value = Discharge> {
    (1.0..20.0f64, 0.01..5.0f64, 1e-5..1.0f64, 0.01..0.99f64).prop_map(|(v0, k_b, k_e, frac)| {
        // v_lb strictly between max(v0 - k_b, 0) and v0.
        let lo = (v0 - k_b).max(0.0);
        Discharge {
            v0,
            k_b,
            k_e,
            v_lb: lo + frac * (v0 - lo),
        }
    })
}

prop_compose! {
    fn estimate()(
        robot in robot_id(),
        seq in any::<u64>(),
        incarnation in any::<u64>(),
        stamp in prop_oneof![Just(0.0), 0.0..1e7f64],
        position in [-1e6..=1e6f64, -1e6..=1e6f64],
        voltage in 1e-3..100.0f64,
        v_m in 1e-3..100.0f64,
        t_a in prop_oneof![-1e9..=1e9f64, -1e3..1e3f64],
        phase in phase(),
        discharge in discharge(),
    ) -> Estimate {
        let discharge = discharge.into();
        Estimate { robot, seq, incarnation, stamp, position, voltage, v_m, t_a, phase, discharge }
    }
}

const FLOAT_FIELDS: [&str; 10] = [
    "stamp",
    "position[0]",
    "position[1]",
    "voltage",
    "v_m",
    "t_a",
    "discharge.v0",
    "discharge.k_b",
    "discharge.k_e",
    "discharge.v_lb",
];

fn exp(e: &Estimate) -> Discharge {
    *e.discharge.exponential().expect("exponential")
}

fn exp_mut(e: &mut Estimate) -> &mut Discharge {
    e.discharge.exponential_mut().expect("exponential")
}

fn set_float(e: &mut Estimate, field: &str, x: f64) {
    let slot = match field {
        "stamp" => &mut e.stamp,
        "position[0]" => &mut e.position[0],
        "position[1]" => &mut e.position[1],
        "voltage" => &mut e.voltage,
        "v_m" => &mut e.v_m,
        "t_a" => &mut e.t_a,
        "discharge.v0" => &mut exp_mut(e).v0,
        "discharge.k_b" => &mut exp_mut(e).k_b,
        "discharge.k_e" => &mut exp_mut(e).k_e,
        "discharge.v_lb" => &mut exp_mut(e).v_lb,
        other => panic!("no field {other}"),
    };
    *slot = x;
}

/// Equal up to one unit in the last place (serde_json's default float parser is not
/// guaranteed to round-trip the last bit).
fn ulp_eq(a: f64, b: f64) -> bool {
    a == b || (a.to_bits() as i64 - b.to_bits() as i64).abs() <= 1
}

fn json_close(a: &Estimate, b: &Estimate) -> bool {
    a.robot == b.robot
        && a.seq == b.seq
        && a.incarnation == b.incarnation
        && a.phase == b.phase
        && ulp_eq(a.stamp, b.stamp)
        && ulp_eq(a.position[0], b.position[0])
        && ulp_eq(a.position[1], b.position[1])
        && ulp_eq(a.voltage, b.voltage)
        && ulp_eq(a.v_m, b.v_m)
        && ulp_eq(a.t_a, b.t_a)
        && ulp_eq(exp(a).v0, exp(b).v0)
        && ulp_eq(exp(a).k_b, exp(b).k_b)
        && ulp_eq(exp(a).k_e, exp(b).k_e)
        && ulp_eq(exp(a).v_lb, exp(b).v_lb)
}

/// A decode that succeeded must have produced a valid estimate.
fn check_decode(bytes: &[u8]) {
    if let Ok(e) = decode(bytes) {
        assert_eq!(e.validate(), Ok(()));
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn generated_estimates_are_valid(e in estimate()) {
        prop_assert_eq!(e.validate(), Ok(()));
    }

    #[test]
    fn binary_round_trip(e in estimate()) {
        let bytes = encode(&e);
        prop_assert_eq!(decode(&bytes), Ok(e.clone()));
        prop_assert_eq!(try_encode(&e), Ok(bytes.clone()));
        let mut buf = vec![0xAA; 7];
        encode_into(&e, &mut buf);
        prop_assert_eq!(buf, bytes);
    }

    #[test]
    fn other_versions_are_refused(e in estimate(), version in any::<u16>()) {
        prop_assume!(version != ESTIMATE_SCHEMA_VERSION);
        let body = &encode(&e)[1..]; // version 1 is one varint byte
        let mut bytes = postcard::to_stdvec(&version).expect("u16 encodes");
        bytes.extend_from_slice(body);
        prop_assert_eq!(
            decode(&bytes),
            Err(WireError::Version { found: version, expected: ESTIMATE_SCHEMA_VERSION })
        );
    }

    #[test]
    fn appended_bytes_are_refused(
        e in estimate(),
        extra in proptest::collection::vec(any::<u8>(), 1..32),
    ) {
        let mut bytes = encode(&e);
        bytes.extend_from_slice(&extra);
        prop_assert_eq!(decode(&bytes), Err(WireError::TrailingBytes { count: extra.len() }));
    }

    #[test]
    fn truncated_encodings_are_refused(e in estimate(), cut in any::<prop::sample::Index>()) {
        let bytes = encode(&e);
        let cut = cut.index(bytes.len()); // 0..len: a strict prefix
        prop_assert!(matches!(decode(&bytes[..cut]), Err(WireError::Malformed(_))));
    }

    #[test]
    fn non_finite_values_are_named(
        e in estimate(),
        field in proptest::sample::select(FLOAT_FIELDS.to_vec()),
        bad in prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY)],
    ) {
        let mut e = e;
        set_float(&mut e, field, bad);
        let expected = Err(WireError::NonFinite { field });
        prop_assert_eq!(e.validate(), expected.clone());
        prop_assert_eq!(decode(&encode(&e)).map(drop), expected.clone());
        prop_assert_eq!(try_encode(&e).map(drop), expected);
    }

    #[test]
    fn mutated_encodings_never_panic(
        e in estimate(),
        flips in proptest::collection::vec((any::<prop::sample::Index>(), 0u8..8), 1..4),
        overwrite in proptest::option::of((any::<prop::sample::Index>(), any::<u8>())),
    ) {
        let mut bytes = encode(&e);
        for (at, bit) in &flips {
            let i = at.index(bytes.len());
            bytes[i] ^= 1 << bit;
        }
        if let Some((at, value)) = overwrite {
            let i = at.index(bytes.len());
            bytes[i] = value;
        }
        check_decode(&bytes);
    }

    #[test]
    fn json_round_trip(e in estimate()) {
        let v = to_json(&e);
        prop_assert_eq!(&v["schema"], &serde_json::Value::from(ESTIMATE_SCHEMA_VERSION));
        let bytes = serde_json::to_vec(&v).expect("serialise");
        let back = from_json(&bytes).expect("valid JSON estimate");
        prop_assert!(json_close(&e, &back), "{:?} vs {:?}", e, back);
    }

    #[test]
    fn json_unknown_fields_are_refused(e in estimate(), name in "[a-z_]{1,12}") {
        let known = [
            "schema", "robot", "seq", "incarnation", "stamp", "position", "voltage", "v_m",
            "t_a", "phase", "discharge",
        ];
        prop_assume!(!known.contains(&name.as_str()));
        let mut v = to_json(&e);
        v[name.as_str()] = serde_json::Value::from(0);
        let bytes = serde_json::to_vec(&v).expect("serialise");
        prop_assert!(matches!(from_json(&bytes), Err(WireError::Malformed(_))));
    }

    #[test]
    fn telemetry_json_round_trip(
        stamp in 0.0..1e7f64,
        position in [-1e6..=1e6f64, -1e6..=1e6f64],
        heading in proptest::option::of(-10.0..10.0f64),
        voltage in proptest::option::of(1e-3..100.0f64),
        energy in 0.0..1e6f64,
        power in proptest::option::of(0.0..1e4f64),
    ) {
        let energy = if voltage.is_none() { Some(energy) } else { None };
        let t = Telemetry { stamp, position, heading, voltage, energy, power };
        let bytes = encode_json(&t).expect("valid telemetry");
        let back: Telemetry = decode_json(&bytes).expect("decodes");
        prop_assert_eq!(back.heading.is_some(), t.heading.is_some());
        prop_assert_eq!(back.voltage.is_some(), t.voltage.is_some());
        prop_assert!(ulp_eq(back.stamp, t.stamp));
        prop_assert!(ulp_eq(back.position[0], t.position[0]));
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(10_000))]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..160)) {
        check_decode(&bytes);
        let _ = from_json(&bytes);
        let _ = decode_json::<Telemetry>(&bytes);
    }

    #[test]
    fn arbitrary_bodies_after_a_valid_version_never_panic(
        body in proptest::collection::vec(any::<u8>(), 0..160),
    ) {
        let mut bytes = vec![ESTIMATE_SCHEMA_VERSION as u8];
        bytes.extend_from_slice(&body);
        check_decode(&bytes);
    }

    #[test]
    fn arbitrary_extensions_and_prefixes(
        e in estimate(),
        cut in any::<prop::sample::Index>(),
        tail in proptest::collection::vec(any::<u8>(), 0..64),
    ) {
        let valid = encode(&e);
        let mut bytes = valid[..cut.index(valid.len() + 1)].to_vec();
        bytes.extend_from_slice(&tail);
        check_decode(&bytes);
        if bytes.len() > valid.len() && bytes.starts_with(&valid) {
            prop_assert_eq!(
                decode(&bytes),
                Err(WireError::TrailingBytes { count: bytes.len() - valid.len() })
            );
        }
    }
}
