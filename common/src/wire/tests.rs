//! Tests of the wire formats: round trips, refusals and fuzzed input.

use super::*;
use crate::battery::TABLE_5_1;

pub(crate) fn sample() -> Estimate {
    Estimate {
        robot: RobotId::new("r1").expect("valid id"),
        seq: 42,
        incarnation: 0xDEAD_BEEF_0000_0001,
        stamp: 12.5,
        position: [3.0, -4.0],
        voltage: 7.9,
        v_m: 7.4,
        t_a: 310.2,
        phase: Phase::Mission,
        discharge: TABLE_5_1.into(),
    }
}

fn exp_mut(e: &mut Estimate) -> &mut Discharge {
    e.discharge.exponential_mut().expect("exponential sample")
}

/// Every float field of an estimate, by the name `NonFinite` uses.
fn float_field<'a>(e: &'a mut Estimate, name: &str) -> &'a mut f64 {
    match name {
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

#[test]
fn round_trip() {
    let e = sample();
    e.validate().expect("sample is valid");
    let bytes = encode(&e);
    assert_eq!(bytes[0], 2, "version first, varint 2");
    assert_eq!(decode(&bytes).expect("decodes"), e);
    assert_eq!(try_encode(&e).expect("valid"), bytes);
    assert_eq!(peek_version(&bytes).expect("version"), 2);
}

#[test]
fn encode_into_reuses_and_clears() {
    let e = sample();
    let mut buf = vec![9u8; 500];
    encode_into(&e, &mut buf);
    assert_eq!(buf, encode(&e));
    let cap = buf.capacity();
    encode_into(&e, &mut buf);
    assert_eq!(buf, encode(&e));
    assert_eq!(buf.capacity(), cap);
}

#[test]
fn layout_is_as_documented() {
    let e = sample();
    let bytes = encode(&e);
    // version 2, string length 2, "r1", seq 42, incarnation, then the floats.
    assert_eq!(&bytes[..5], &[2, 2, b'r', b'1', 42]);
    // 0xDEADBEEF00000001 >= 2^63 needs 10 varint bytes.
    let floats_start = 5 + 10;
    assert_eq!(
        &bytes[floats_start..floats_start + 8],
        &12.5f64.to_le_bytes()
    );
    // stamp 8, position 16, voltage/v_m/t_a 24, phase 1, model 1, discharge 32.
    assert_eq!(bytes.len(), floats_start + 8 + 16 + 24 + 1 + 1 + 32);
    assert_eq!(
        &bytes[bytes.len() - 32..bytes.len() - 24],
        &8.1f64.to_le_bytes()
    );
    assert_eq!(bytes[bytes.len() - 33], 0, "model exponential = 0");
    assert_eq!(bytes[bytes.len() - 34], 0, "phase mission = 0");
}

#[test]
fn other_versions_are_refused() {
    let mut bytes = encode(&sample());
    // Version 1 (the exponential-only layout) is refused like any other.
    for found in [1u16, 3, 0] {
        bytes[0] = found as u8;
        assert_eq!(
            decode(&bytes),
            Err(WireError::Version { found, expected: 2 })
        );
    }
    // A version that does not fit a u16 is malformed.
    assert!(matches!(
        decode(&[0xFF, 0xFF, 0xFF, 0x01]),
        Err(WireError::Malformed(_))
    ));
    assert!(matches!(decode(&[]), Err(WireError::Malformed(_))));
}

#[test]
fn trailing_bytes_are_refused() {
    let mut bytes = encode(&sample());
    bytes.push(0);
    assert_eq!(decode(&bytes), Err(WireError::TrailingBytes { count: 1 }));
    bytes.extend_from_slice(&[1, 2, 3]);
    assert_eq!(decode(&bytes), Err(WireError::TrailingBytes { count: 4 }));
}

#[test]
fn non_finite_fields_are_named() {
    for field in FLOAT_FIELDS {
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut e = sample();
            *float_field(&mut e, field) = bad;
            let expected = Err(WireError::NonFinite { field });
            assert_eq!(e.validate(), expected, "{field} = {bad}");
            assert_eq!(decode(&encode(&e)).map(drop), expected, "{field} = {bad}");
            assert_eq!(try_encode(&e).map(drop), expected);
        }
    }
}

#[test]
fn nan_is_reported_before_range_errors() {
    let mut e = sample();
    e.voltage = -1.0;
    exp_mut(&mut e).k_e = f64::NAN;
    assert_eq!(
        e.validate(),
        Err(WireError::NonFinite {
            field: "discharge.k_e"
        })
    );
}

#[test]
fn impossible_values_are_refused() {
    let cases: Vec<(&str, f64)> = vec![
        ("voltage", 0.0),
        ("voltage", -7.9),
        ("v_m", 0.0),
        ("v_m", -1.0),
        ("stamp", -0.001),
        ("position[0]", 1e6 + 1.0),
        ("position[1]", -2e6),
        ("t_a", 1e9 + 1.0),
        ("t_a", -1e10),
        ("discharge.v0", 0.0),
        ("discharge.k_b", -1.0),
        ("discharge.k_e", 0.0),
        ("discharge.v_lb", -7.2),
        ("discharge.v_lb", 8.1), // = v0
        ("discharge.v_lb", 6.9), // < v0 - k_b
        ("discharge.v0", 9.5),   // v_lb 7.2 <= 9.5 - 1.1911
    ];
    for (field, value) in cases {
        let mut e = sample();
        *float_field(&mut e, field) = value;
        let err = e.validate().expect_err("accepted an impossible value");
        let reported = match &err {
            WireError::Invalid { field, .. } => *field,
            other => panic!("{field} = {value}: unexpected {other:?}"),
        };
        let expected = if field == "discharge.v0" && value > 0.0 {
            "discharge.v_lb"
        } else {
            field
        };
        assert_eq!(reported, expected, "{field} = {value}: {err}");
        assert_eq!(decode(&encode(&e)), Err(err));
    }
}

#[test]
fn edge_values_are_accepted() {
    let mut e = sample();
    e.stamp = 0.0;
    e.position = [1e6, -1e6];
    e.t_a = -1e9;
    e.voltage = 1e-9;
    e.phase = Phase::Charging;
    e.seq = u64::MAX;
    e.incarnation = 0;
    assert_eq!(decode(&encode(&e)).expect("valid"), e);
}

#[test]
fn invalid_robot_id_is_an_id_error() {
    // Hand-craft a body with the id "a/b".
    let e = sample();
    let mut bytes = encode(&e);
    assert_eq!(&bytes[1..4], &[2, b'r', b'1']);
    bytes.splice(1..4, [3, b'a', b'/', b'b']);
    match decode(&bytes) {
        Err(WireError::Id(err)) => assert_eq!(err.id, "a/b"),
        other => panic!("unexpected {other:?}"),
    }
    // Invalid UTF-8 is malformed.
    let mut bytes = encode(&e);
    bytes[2] = 0xFF;
    assert!(matches!(decode(&bytes), Err(WireError::Malformed(_))));
}

#[test]
fn huge_length_prefixes_do_not_allocate_or_panic() {
    // version 2, then a string length of u64::MAX (10-byte varint), then a few bytes.
    let mut bytes = vec![2u8];
    bytes.extend_from_slice(&[0xFF; 9]);
    bytes.push(0x01);
    bytes.extend_from_slice(b"abc");
    assert!(matches!(decode(&bytes), Err(WireError::Malformed(_))));
    // Length just above what is left.
    let e = sample();
    let mut bytes = encode(&e);
    bytes[1] = 0x7F;
    assert!(decode(&bytes).is_err());
    // Overlong varint (11 bytes).
    let mut bytes = vec![2u8];
    bytes.extend_from_slice(&[0x80; 10]);
    bytes.push(0x00);
    assert!(matches!(decode(&bytes), Err(WireError::Malformed(_))));
}

#[test]
fn unknown_phase_is_malformed() {
    let mut bytes = encode(&sample());
    let phase_at = bytes.len() - 34;
    bytes[phase_at] = 3;
    assert!(matches!(decode(&bytes), Err(WireError::Malformed(_))));
}

#[test]
fn json_round_trip_and_shape() {
    let e = sample();
    let v = to_json(&e);
    assert_eq!(v["schema"], 2);
    assert_eq!(v["robot"], "r1");
    assert_eq!(v["phase"], "mission");
    assert_eq!(v["discharge"]["exponential"]["k_b"], 1.1911);
    let bytes = serde_json::to_vec(&v).expect("serialise");
    assert_eq!(from_json(&bytes).expect("decodes"), e);
    assert_eq!(from_json_value(v).expect("decodes"), e);
}

#[test]
fn json_is_strict() {
    let v = to_json(&sample());
    let mut extra = v.clone();
    extra["extra"] = 1.into();
    assert!(
        matches!(from_json_value(extra), Err(WireError::Malformed(m)) if m.contains("unknown field"))
    );
    let mut extra = v.clone();
    extra["discharge"]["exponential"]["k_x"] = 1.into();
    assert!(matches!(
        from_json_value(extra),
        Err(WireError::Malformed(_))
    ));
    let mut missing = v.clone();
    missing
        .as_object_mut()
        .expect("object")
        .remove("incarnation");
    assert!(matches!(
        from_json_value(missing),
        Err(WireError::Malformed(_))
    ));
    let mut v2 = v.clone();
    v2["schema"] = 1.into();
    assert_eq!(
        from_json_value(v2),
        Err(WireError::Version {
            found: 1,
            expected: 2
        })
    );
    let mut bad_id = v.clone();
    bad_id["robot"] = "a b".into();
    assert!(matches!(from_json_value(bad_id), Err(WireError::Id(_))));
    let mut bad_phase = v.clone();
    bad_phase["phase"] = "Mission".into();
    assert!(matches!(
        from_json_value(bad_phase),
        Err(WireError::Malformed(_))
    ));
    let mut neg = v.clone();
    neg["voltage"] = (-1.0).into();
    assert!(matches!(
        from_json_value(neg),
        Err(WireError::Invalid {
            field: "voltage",
            ..
        })
    ));
    let mut null = v.clone();
    null["t_a"] = serde_json::Value::Null;
    assert!(matches!(
        from_json_value(null),
        Err(WireError::Malformed(_))
    ));
    let text = serde_json::to_string(&v).expect("serialise");
    assert!(from_json(format!("{text} x").as_bytes()).is_err());
    assert!(from_json(text.replace("7.9", "NaN").as_bytes()).is_err());
    assert!(from_json(text.replace("7.9", "1e400").as_bytes()).is_err());
}

#[test]
fn telemetry_examples() {
    let t: Telemetry =
        decode_json(br#"{"stamp": 12.5, "position": [3.0, -4.0], "heading": 0.3, "voltage": 7.9}"#)
            .expect("valid");
    assert_eq!(t.voltage, Some(7.9));
    assert_eq!(t.energy, None);
    let t: Telemetry =
        decode_json(br#"{"stamp": 0, "position": [0, 0], "energy": 10.0, "voltage": null}"#)
            .expect("valid");
    assert_eq!(t.energy, Some(10.0));
    let bytes = encode_json(&t).expect("valid");
    assert_eq!(
        std::str::from_utf8(&bytes).expect("utf-8"),
        r#"{"stamp":0.0,"position":[0.0,0.0],"energy":10.0}"#
    );
    assert_eq!(decode_json::<Telemetry>(&bytes).expect("valid"), t);

    // Which of voltage and energy is required depends on the framework: the agent decides.
    let bare: Telemetry = decode_json(br#"{"stamp": 1, "position": [0, 0]}"#).expect("well-formed");
    assert_eq!((bare.voltage, bare.energy), (None, None));
    assert!(matches!(
        decode_json::<Telemetry>(br#"{"stamp": 1, "position": [0, 0], "voltage": 7, "x": 1}"#),
        Err(WireError::Malformed(_))
    ));
    assert!(matches!(
        decode_json::<Telemetry>(br#"{"stamp": 1, "position": [0, 0], "voltage": -7}"#),
        Err(WireError::Invalid {
            field: "voltage",
            ..
        })
    ));
    assert!(matches!(
        decode_json::<Telemetry>(br#"{"stamp": 1, "position": [0, 0], "energy": -7}"#),
        Err(WireError::Invalid {
            field: "energy",
            ..
        })
    ));
    assert!(matches!(
        decode_json::<Telemetry>(br#"{"stamp": -1, "position": [0, 0], "voltage": 7}"#),
        Err(WireError::Invalid { field: "stamp", .. })
    ));
    assert!(matches!(
        decode_json::<Telemetry>(br#"{"stamp": 1, "position": [0, 0, 0], "voltage": 7}"#),
        Err(WireError::Malformed(_))
    ));
    let mut t = Telemetry {
        stamp: 1.0,
        position: [0.0, 0.0],
        heading: Some(f64::NAN),
        voltage: Some(7.0),
        energy: None,
        power: None,
    };
    assert_eq!(t.validate(), Err(WireError::NonFinite { field: "heading" }));
    assert_eq!(
        encode_json(&t),
        Err(WireError::NonFinite { field: "heading" })
    );
    t.heading = None;
    t.position[1] = f64::INFINITY;
    assert_eq!(
        t.validate(),
        Err(WireError::NonFinite {
            field: "position[1]"
        })
    );
    t.position[1] = 0.0;
    t.voltage = Some(f64::NAN);
    assert_eq!(t.validate(), Err(WireError::NonFinite { field: "voltage" }));
    t.voltage = None;
    t.energy = Some(f64::INFINITY);
    assert_eq!(t.validate(), Err(WireError::NonFinite { field: "energy" }));
    t.energy = Some(1.0);
    t.power = Some(f64::NAN);
    assert_eq!(t.validate(), Err(WireError::NonFinite { field: "power" }));
    t.power = Some(-1.0);
    assert!(matches!(
        t.validate(),
        Err(WireError::Invalid { field: "power", .. })
    ));
    t.power = Some(40.0);
    let bytes = encode_json(&t).expect("valid");
    assert!(std::str::from_utf8(&bytes)
        .expect("utf-8")
        .ends_with(r#""energy":1.0,"power":40.0}"#));
    assert_eq!(decode_json::<Telemetry>(&bytes).expect("valid"), t);
    t.power = None;
    t.stamp = f64::NAN;
    assert_eq!(t.validate(), Err(WireError::NonFinite { field: "stamp" }));
}

#[test]
fn nominal_examples() {
    let n: Nominal = decode_json(br#"{"stamp": 12.5, "u": [0.5, 0.0]}"#).expect("valid");
    assert_eq!(n.u, [0.5, 0.0]);
    assert!(matches!(
        decode_json::<Nominal>(br#"{"stamp": 12.5, "u": [0.5, 0.0], "v": 1}"#),
        Err(WireError::Malformed(_))
    ));
    assert!(matches!(
        decode_json::<Nominal>(br#"{"stamp": 12.5, "u": [5000, 0.0]}"#),
        Err(WireError::Invalid { field: "u[0]", .. })
    ));
    let n = Nominal {
        stamp: 1.0,
        u: [0.0, f64::NAN],
    };
    assert_eq!(n.validate(), Err(WireError::NonFinite { field: "u[1]" }));
}

#[test]
fn command_examples() {
    let c: Command = decode_json(
        br#"{"stamp": 12.5, "telemetry_stamp": 12.48, "valid_until": 13.0, "u": [0.4, 0.1], "v": 0.41, "omega": 0.2, "mode": "filtered"}"#,
    )
    .expect("valid");
    assert_eq!(c.mode, CommandMode::Filtered);
    assert_eq!(c.telemetry_stamp, Some(12.48));
    assert!(c.is_valid_at(13.0) && !c.is_valid_at(13.01));
    for mode in CommandMode::ALL {
        let text = mode.as_str();
        let json = format!(r#"{{"stamp": 1, "valid_until": 2, "u": [0, 0], "mode": "{text}"}}"#);
        let c: Command = decode_json(json.as_bytes()).expect("valid");
        assert_eq!(c.mode, mode);
        assert_eq!(
            serde_json::to_value(mode).expect("serialise"),
            serde_json::Value::from(text)
        );
    }
    assert!(matches!(
        decode_json::<Command>(br#"{"stamp": 1, "valid_until": 2, "u": [0, 0], "mode": "stop"}"#),
        Err(WireError::Malformed(_))
    ));
    assert!(matches!(
        decode_json::<Command>(br#"{"stamp": 1, "u": [0, 0], "mode": "hold"}"#),
        Err(WireError::Malformed(_))
    ));
    assert!(matches!(
        decode_json::<Command>(br#"{"stamp": 2, "valid_until": 1, "u": [0, 0], "mode": "hold"}"#),
        Err(WireError::Invalid {
            field: "valid_until",
            ..
        })
    ));
    let mut c = Command {
        stamp: 1.0,
        telemetry_stamp: None,
        valid_until: 1.5,
        u: [0.0, 0.0],
        v: Some(f64::NAN),
        omega: None,
        mode: CommandMode::Passed,
    };
    assert_eq!(c.validate(), Err(WireError::NonFinite { field: "v" }));
    c.v = None;
    c.omega = Some(f64::NEG_INFINITY);
    assert_eq!(c.validate(), Err(WireError::NonFinite { field: "omega" }));
    c.omega = Some(1e4);
    assert!(matches!(
        c.validate(),
        Err(WireError::Invalid { field: "omega", .. })
    ));
    c.omega = None;
    let bytes = encode_json(&c).expect("valid");
    assert_eq!(
        std::str::from_utf8(&bytes).expect("utf-8"),
        r#"{"stamp":1.0,"valid_until":1.5,"u":[0.0,0.0],"mode":"passed"}"#
    );
}

#[test]
fn path_examples() {
    let p: PathMsg =
        decode_json(br#"{"stamp": 12.5, "waypoints": [[3.0, -4.0], [1.0, -1.0], [0, 0]]}"#)
            .expect("valid");
    assert_eq!(p.waypoints.len(), 3);
    assert!(matches!(
        decode_json::<PathMsg>(br#"{"stamp": 12.5, "waypoints": [[3.0, -4.0]]}"#),
        Err(WireError::Invalid {
            field: "waypoints",
            ..
        })
    ));
    let mut p = PathMsg {
        stamp: 0.0,
        waypoints: vec![[0.0, 0.0]; MAX_PATH_WAYPOINTS],
    };
    p.validate().expect("1024 waypoints are fine");
    p.waypoints.push([0.0, 0.0]);
    assert!(matches!(
        p.validate(),
        Err(WireError::Invalid {
            field: "waypoints",
            ..
        })
    ));
    p.waypoints.truncate(2);
    p.waypoints[1] = [f64::NAN, 0.0];
    assert_eq!(
        p.validate(),
        Err(WireError::NonFinite { field: "waypoints" })
    );
    p.waypoints[1] = [0.0, 2e6];
    assert!(matches!(
        p.validate(),
        Err(WireError::Invalid {
            field: "waypoints",
            ..
        })
    ));
}

#[test]
fn ageing() {
    let e = sample();
    assert_eq!(e.t_a_at(e.stamp), e.t_a);
    assert!((e.t_a_at(e.stamp + 10.0) - (e.t_a - 10.0)).abs() < 1e-12);
    assert_eq!(e.position_vec(), crate::Vec2::new(3.0, -4.0));
}

/// A chapter-4 estimate: `E` 12 V, `E_min` 10.5 V, `T_L` (4.12), Table 4.1.
fn linear_sample() -> Estimate {
    let b = crate::battery::TABLE_4_1;
    Estimate {
        voltage: 12.0,
        v_m: 10.5,
        t_a: b.arrival_time(12.0, 10.5),
        discharge: b.into(),
        ..sample()
    }
}

#[test]
fn a_linear_estimate_round_trips_and_says_its_model() {
    let e = linear_sample();
    e.validate().expect("valid");
    let bytes = encode(&e);
    assert_eq!(bytes[bytes.len() - 33], 1, "model linear = 1");
    assert_eq!(
        &bytes[bytes.len() - 32..bytes.len() - 24],
        &0.012f64.to_le_bytes(),
        "k_e first"
    );
    assert_eq!(
        &bytes[bytes.len() - 8..],
        &10.0f64.to_le_bytes(),
        "e_lb last"
    );
    let back = decode(&bytes).expect("decodes");
    assert_eq!(back, e);
    assert_eq!(back.discharge.kind(), ModelKind::Linear);
    assert_eq!(sample().discharge.kind(), ModelKind::Exponential);
    // JSON: the model is the key.
    let v = to_json(&e);
    assert_eq!(v["discharge"]["linear"]["k_ch"], 0.5);
    assert_eq!(v["discharge"]["linear"]["e_max"], 13.2);
    let text = serde_json::to_vec(&v).expect("serialise");
    assert_eq!(from_json(&text).expect("decodes"), e);
    // An unknown model, or exponential fields under the linear key, are malformed.
    let mut other = v.clone();
    other["discharge"] = serde_json::json!({"quadratic": {"k_e": 1.0}});
    assert!(matches!(
        from_json_value(other),
        Err(WireError::Malformed(_))
    ));
    let mut mixed = v.clone();
    mixed["discharge"]["linear"]["v0"] = 8.1.into();
    assert!(matches!(
        from_json_value(mixed),
        Err(WireError::Malformed(_))
    ));
    // A model index beyond linear is malformed.
    let mut bytes = encode(&e);
    let at = bytes.len() - 33;
    bytes[at] = 2;
    assert!(matches!(decode(&bytes), Err(WireError::Malformed(_))));
}

#[test]
fn impossible_linear_parameters_are_named() {
    let set = |f: fn(&mut LinearDischarge)| {
        let mut e = linear_sample();
        if let DischargeModel::Linear(d) = &mut e.discharge {
            f(d);
        }
        e.validate()
    };
    let field = |r: Result<(), WireError>| match r {
        Err(WireError::Invalid { field, .. }) | Err(WireError::NonFinite { field }) => field,
        other => panic!("unexpected {other:?}"),
    };
    assert_eq!(field(set(|d| d.k_e = 0.0)), "discharge.k_e");
    assert_eq!(field(set(|d| d.k_ch = -0.5)), "discharge.k_ch");
    assert_eq!(field(set(|d| d.e_max = f64::NAN)), "discharge.e_max");
    assert_eq!(field(set(|d| d.e_lb = 13.2)), "discharge.e_lb");
    assert_eq!(field(set(|d| d.e_lb = 0.0)), "discharge.e_lb");
}
