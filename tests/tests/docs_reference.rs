//! The reference pages cannot drift from the code: every name they document is checked
//! against the types that define it.

use std::path::PathBuf;

use homeward_agent::config::AgentConfig;
use homeward_agent::core::input::InputReject;
use homeward_common::battery::TABLE_5_1;
use homeward_common::peers::{Reject, Suspicion, MAX_RIVALS};
use homeward_common::wire::CommandMode;

fn page(name: &str) -> String {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("docs")
        .join(name);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    // Line breaks are the prose's, not the facts'.
    text.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// The field names of a serialised struct.
fn keys(v: serde_json::Value) -> Vec<String> {
    v.as_object()
        .map(|o| o.keys().cloned().collect())
        .unwrap_or_default()
}

fn missing<'a>(text: &str, names: impl IntoIterator<Item = &'a str>) -> Vec<&'a str> {
    names
        .into_iter()
        .filter(|n| !text.contains(&format!("`{n}`")))
        .collect()
}

#[test]
fn robot_io_documents_every_command_mode_and_input_refusal() {
    let text = page("robot-io.md");
    let modes = missing(&text, CommandMode::ALL.iter().map(|m| m.as_str()));
    assert!(
        modes.is_empty(),
        "docs/robot-io.md misses command modes {modes:?}"
    );
    let reasons = missing(&text, InputReject::ALL.iter().map(|r| r.as_str()));
    assert!(
        reasons.is_empty(),
        "docs/robot-io.md misses refusals {reasons:?}"
    );
    // Every [control] setting it names exists, with the default it states.
    let c = AgentConfig::default().control;
    for (field, default) in [
        ("control.command_ttl_s", c.command_ttl_s),
        ("control.max_input_future_s", c.max_input_future_s),
        ("control.frozen_after_s", c.frozen_after_s),
    ] {
        assert!(text.contains(&format!("`{field}`")), "{field} documented");
        let stated = format!("{field}` ({default} s");
        let stated_default = format!("(default {default} s");
        assert!(
            text.contains(&stated) || text.contains(&stated_default),
            "docs/robot-io.md states the default of {field} ({default} s)"
        );
    }
    for field in [
        "telemetry_timeout_s",
        "nominal_timeout_s",
        "voltage_max",
        "on_telemetry_loss",
        "rate_hz",
    ] {
        assert!(
            text.contains(&format!("control.{field}")),
            "control.{field} documented"
        );
    }
}

#[test]
fn the_energy_guarantee_documents_every_verdict_on_peers() {
    let text = page("energy-guarantee.md");
    let verdicts = missing(&text, Suspicion::ALL.iter().map(|s| s.as_str()));
    assert!(
        verdicts.is_empty(),
        "docs/energy-guarantee.md misses verdicts {verdicts:?}"
    );
    let refusals = missing(
        &text,
        [
            Reject::SeqJump,
            Reject::SeqConflict,
            Reject::OutOfOrder,
            Reject::IncarnationConflict,
            Reject::OwnRobotId,
        ]
        .iter()
        .map(|r| r.as_str()),
    );
    assert!(
        refusals.is_empty(),
        "docs/energy-guarantee.md misses {refusals:?}"
    );
    let rivals = format!("`MAX_RIVALS` = {} per id", MAX_RIVALS);
    assert!(
        text.contains(&rivals),
        "docs/energy-guarantee.md states {rivals}"
    );
    let p = AgentConfig::default().peers;
    for (field, _) in [
        ("t_a_tolerance_s", p.t_a_tolerance_s),
        ("check_window_s", p.check_window_s),
        ("min_discharge_ratio", p.min_discharge_ratio),
        ("overdue_slack_s", p.overdue_slack_s),
        ("quarantine_s", p.quarantine_s),
    ] {
        assert!(
            text.contains(&format!("`{field}`")),
            "peers.{field} documented"
        );
    }
}

#[test]
fn the_simulated_robot_documents_every_field() {
    let text = page("simulator.md");
    let defaults = toml::Table::try_from(homeward_sim::robot::config::RobotConfig::default())
        .expect("defaults serialise");
    // `seed`, `start` and `initial_voltage` are unset by default and do not serialise.
    let fields: Vec<String> = defaults
        .keys()
        .cloned()
        .chain(["seed", "start", "initial_voltage"].map(String::from))
        .collect();
    let undocumented: Vec<&String> = fields
        .iter()
        .filter(|f| !text.contains(&format!("`{f}")) && !text.contains(&format!("`[{f}]`")))
        .collect();
    assert!(
        undocumented.is_empty(),
        "docs/simulator.md misses the robot's fields {undocumented:?}"
    );
}

/// Every setting of the station, every field of its `log` status and every finding of
/// `log --check` is named in docs/station.md.
#[test]
fn the_station_page_documents_every_setting_log_field_and_finding() {
    use homeward_station::eventlog::Finding;
    use homeward_station::service::config::StationConfig;
    use homeward_station::service::status::LogStatus;
    let text = page("station.md");
    let settings = keys(serde_json::to_value(StationConfig::default()).expect("json"));
    let log = keys(serde_json::to_value(LogStatus::default()).expect("json"));
    let findings: Vec<String> = [
        Finding::CorruptLine {
            line: 1,
            offset: 0,
            bytes: 1,
            problem: String::new(),
        },
        Finding::DuplicateSeq { line: 1, seq: 1 },
        Finding::OutOfOrder {
            line: 1,
            seq: 1,
            after: 2,
        },
        Finding::Gap { from: 1, to: 1 },
        Finding::BadTail {
            offset: 0,
            bytes: 1,
            records: 1,
        },
    ]
    .iter()
    .map(|f| {
        serde_json::to_value(f).expect("json")["kind"]
            .as_str()
            .expect("kind")
            .to_owned()
    })
    .collect();
    for (what, names) in [
        ("settings", settings),
        ("log fields", log),
        ("findings", findings),
    ] {
        let absent = missing(&text, names.iter().map(String::as_str));
        assert!(
            absent.is_empty(),
            "docs/station.md misses {what} {absent:?}"
        );
    }
}

#[test]
fn the_keys_page_states_every_payload_bound() {
    use homeward_common::limits::PayloadClass;
    let text = page("keys.md");
    for class in PayloadClass::ALL {
        let row = format!("| `{}` |", class.as_str());
        let line = text
            .split(&row)
            .nth(1)
            .unwrap_or_else(|| panic!("docs/keys.md has no row for `{}`", class.as_str()));
        let cell = line.split('|').nth(1).unwrap_or("").trim();
        assert_eq!(
            cell,
            format!("{} bytes", class.max_bytes()),
            "docs/keys.md states the bound of `{}`",
            class.as_str()
        );
    }
}

#[test]
fn the_dashboard_page_documents_its_settings_rows_alarms_and_topics() {
    use homeward_station::dashboard::board::Row;
    use homeward_station::dashboard::DashboardSettings;
    let text = page("dashboard.md");
    let settings = keys(serde_json::to_value(DashboardSettings::default()).expect("json"));
    let row = Row {
        robot: String::new(),
        stamp: None,
        phase: None,
        voltage: None,
        v_lb: None,
        margin: None,
        v_m: None,
        t_a: None,
        arrival_at: None,
        order: None,
        binding: None,
        mode: None,
        peers_in_view: None,
        inside: false,
        estimate_age: None,
        status_age: None,
        stale: false,
        cycles: 0,
        alarms: Vec::new(),
    };
    let fields = keys(serde_json::to_value(row).expect("json"));
    let alarms = homeward_station::dashboard::board::ALARMS
        .map(str::to_owned)
        .to_vec();
    let schemas = homeward_station::dashboard::record::SCHEMAS
        .iter()
        .map(|(_, name, _)| (*name).to_owned())
        .collect();
    for (what, names) in [
        ("settings", settings),
        ("row fields", fields),
        ("alarms", alarms),
        ("schemas", schemas),
    ] {
        let absent = missing(&text, names.iter().map(String::as_str));
        assert!(
            absent.is_empty(),
            "docs/dashboard.md misses {what} {absent:?}"
        );
    }
}

/// The `| \`name\` | meaning | default |` rows of `text` that do not show `defaults`' value.
fn settings_table_misses(text: &str, defaults: serde_json::Value) -> Vec<String> {
    let obj = defaults.as_object().expect("a table");
    let mut absent = Vec::new();
    for (name, value) in obj {
        // Rust's `Display` of 5.0 is `5`, as the table writes it.
        let shown = value
            .as_f64()
            .map_or_else(|| value.to_string(), |f| f.to_string());
        let head = format!("| `{name}` |");
        // The row is `| name | meaning | default |`: the default is its third cell.
        let default = text
            .find(&head)
            .and_then(|i| text[i + head.len()..].split('|').nth(1))
            .map(str::trim);
        if default != Some(shown.as_str()) {
            absent.push(format!("{name} = {shown}"));
        }
    }
    absent
}

#[test]
fn the_estimator_page_documents_every_setting_with_its_default_and_the_report() {
    let text = page("estimator.md");
    let defaults = serde_json::to_value(homeward_common::estimator::EstimatorSettings::default())
        .expect("serialises");
    let absent = settings_table_misses(&text, defaults);
    assert!(
        absent.is_empty(),
        "docs/estimator.md misses settings {absent:?}"
    );
    let settings = homeward_common::estimator::EstimatorSettings {
        enabled: true,
        ..Default::default()
    };
    let battery = TABLE_5_1.battery();
    let e =
        homeward_common::estimator::BatteryEstimator::new(settings, battery, 7.2).expect("valid");
    let report = serde_json::to_value(e.report()).expect("serialises");
    let fields = keys(report);
    let undocumented = missing(&text, fields.iter().map(String::as_str));
    assert!(
        undocumented.is_empty(),
        "docs/estimator.md misses report fields {undocumented:?}"
    );
}

#[test]
fn the_estimator_page_documents_the_power_fit() {
    use homeward_common::estimator::power::{PowerFit, PowerFitSettings};
    let text = page("estimator.md");
    let section = &text[text.find("## FW2: the power model").expect("the section")..];
    let defaults = serde_json::to_value(PowerFitSettings::default()).expect("serialises");
    let absent = settings_table_misses(section, defaults);
    assert!(
        absent.is_empty(),
        "the power fit misses settings {absent:?}"
    );
    let prior = homeward_common::power::UnicyclePower::scout_mini_with_payload().linear();
    let fit = PowerFit::new(prior, PowerFitSettings::default()).expect("valid");
    let fields = keys(serde_json::to_value(fit.report(0.5, 1.0)).expect("serialises"));
    let undocumented = missing(section, fields.iter().map(String::as_str));
    assert!(
        undocumented.is_empty(),
        "the power fit misses report fields {undocumented:?}"
    );
}

#[test]
fn the_fw2_page_documents_every_path_setting_reserve_field_and_counter() {
    use homeward_common::homing::{HomingCounters, HomingSettings};
    use homeward_common::path::TurningReserve;
    let text = page("fw2.md");
    let settings = keys(serde_json::to_value(HomingSettings::default()).expect("serialises"));
    let absent: Vec<_> = settings
        .iter()
        .filter(|k| !text.contains(&format!("`path.{k}")))
        .collect();
    assert!(
        absent.is_empty(),
        "docs/fw2.md misses path settings {absent:?}"
    );
    for (what, value) in [
        (
            "reserve fields",
            serde_json::to_value(TurningReserve::default()),
        ),
        ("counters", serde_json::to_value(HomingCounters::default())),
        (
            "admission counts",
            serde_json::to_value(homeward_agent::status::AdmissionCounters::default()),
        ),
    ] {
        let names = keys(value.expect("serialises"));
        let undocumented = missing(&text, names.iter().map(String::as_str));
        assert!(
            undocumented.is_empty(),
            "docs/fw2.md misses {what} {undocumented:?}"
        );
    }
}

/// Every setting of the differential drive's plant, and each body of the maze robot, is named
/// in docs/drive.md.
#[test]
fn the_drive_page_documents_every_plant_setting_and_maze_body() {
    use homeward_sim::drive::settings::DriveSettings;
    let text = page("drive.md");
    // An optional setting is written only when set.
    let all = DriveSettings {
        current_limit: Some(1.0),
        ..DriveSettings::default()
    };
    let settings = keys(serde_json::to_value(all).expect("json"));
    let mut gaps: Vec<String> = missing(&text, settings.iter().map(String::as_str))
        .into_iter()
        .map(String::from)
        .collect();
    // The maze's bodies as a config file writes them, and the flag that picks the drive.
    use homeward_sim::exploration::MazeBody;
    let bodies = [
        MazeBody::Unicycle,
        MazeBody::DifferentialDrive {
            plant: DriveSettings::default(),
        },
    ];
    for body in bodies {
        let tag = serde_json::to_value(body).expect("json")["type"].clone();
        let written = format!("type = {tag}");
        if !text.contains(&written) {
            gaps.push(written);
        }
    }
    if !text.contains("explore --drive") {
        gaps.push("explore --drive".to_string());
    }
    assert!(gaps.is_empty(), "docs/drive.md misses {gaps:?}");
}
