//! The systemd units in `deploy/systemd` are hardened, name flags the binaries accept, and pass
//! `systemd-analyze verify` where the machine has it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// `section → key → values` (a key may repeat).
type Unit = BTreeMap<String, BTreeMap<String, Vec<String>>>;

fn parse(text: &str) -> Unit {
    let mut unit = Unit::new();
    let mut section = String::new();
    for line in text.lines().map(str::trim) {
        if line.is_empty() || line.starts_with('#') || line.starts_with(';') {
            continue;
        }
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            section = name.to_string();
            continue;
        }
        let (k, v) = line.split_once('=').expect("key=value line");
        unit.entry(section.clone())
            .or_default()
            .entry(k.trim().to_string())
            .or_default()
            .push(v.trim().to_string());
    }
    unit
}

fn get<'a>(unit: &'a Unit, section: &str, key: &str) -> &'a str {
    unit.get(section)
        .and_then(|s| s.get(key))
        .and_then(|v| v.last())
        .map(String::as_str)
        .unwrap_or_else(|| panic!("[{section}] {key}= missing"))
}

/// The workspace's built binary `name` (cargo builds every binary before running tests).
fn binary(name: &str) -> Option<PathBuf> {
    let exe = std::env::current_exe().ok()?;
    let dir = exe.parent()?.parent()?;
    let path = dir.join(name);
    path.exists().then_some(path)
}

fn check_hardening(unit: &Unit) {
    assert_eq!(get(unit, "Service", "DynamicUser"), "yes");
    assert_eq!(get(unit, "Service", "ProtectSystem"), "strict");
    assert_eq!(get(unit, "Service", "NoNewPrivileges"), "yes");
    assert_eq!(get(unit, "Service", "Restart"), "on-failure");
    assert_eq!(get(unit, "Service", "KillSignal"), "SIGTERM");
    assert_eq!(
        get(unit, "Service", "RestartPreventExitStatus"),
        "2",
        "config errors must not restart-loop"
    );
    assert_eq!(get(unit, "Install", "WantedBy"), "multi-user.target");
}

/// Every `--flag` of `ExecStart` appears in the binary's `--help` for that subcommand.
fn check_flags(exec: &str, binary_name: &str, subcommand: Option<&str>) {
    let Some(bin) = binary(binary_name) else {
        eprintln!("{binary_name} not built; flag check skipped (run `cargo test --workspace`)");
        return;
    };
    let mut cmd = Command::new(bin);
    if let Some(s) = subcommand {
        cmd.arg(s);
    }
    let help = cmd.arg("--help").output().expect("runs --help");
    assert!(help.status.success());
    let help = String::from_utf8_lossy(&help.stdout);
    for flag in exec.split_whitespace().filter(|w| w.starts_with("--")) {
        assert!(
            help.contains(flag),
            "{binary_name} does not accept {flag} (ExecStart: {exec})"
        );
    }
}

fn verify_with_systemd(unit_file: &str, instance: &str, binary_name: &str) {
    if Command::new("systemd-analyze")
        .arg("--version")
        .output()
        .is_err()
    {
        eprintln!("systemd-analyze not installed; directive checks only");
        return;
    }
    let dir = std::env::temp_dir().join(format!("homeward-units-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let text =
        std::fs::read_to_string(repo().join("deploy/systemd").join(unit_file)).expect("unit");
    // verify checks that ExecStart's program exists: point it at the built binary.
    let program = binary(binary_name).unwrap_or_else(|| PathBuf::from("/bin/true"));
    let text = text.replace(
        &format!("/usr/local/bin/{binary_name}"),
        &program.to_string_lossy(),
    );
    let path = dir.join(unit_file.replace("@.", &format!("@{instance}.")));
    std::fs::write(&path, text).expect("write unit");
    let out = Command::new("systemd-analyze")
        .args(["verify", "--man=no"])
        .arg(&path)
        .output()
        .expect("systemd-analyze runs");
    let _ = std::fs::remove_dir_all(&dir);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "systemd-analyze verify failed: {stderr}"
    );
    assert!(
        !stderr.contains(unit_file.split('@').next().unwrap_or(unit_file)),
        "systemd-analyze warned about the unit: {stderr}"
    );
}

#[test]
fn agent_unit_is_hardened_and_valid() {
    let text = std::fs::read_to_string(repo().join("deploy/systemd/homeward-agent@.service"))
        .expect("unit");
    let unit = parse(&text);
    check_hardening(&unit);
    let exec = get(&unit, "Service", "ExecStart");
    assert!(exec.starts_with("/usr/local/bin/homeward-agent "));
    assert!(
        exec.contains("--robot %i"),
        "the instance name is the robot id"
    );
    check_flags(exec, "homeward-agent", None);
    verify_with_systemd("homeward-agent@.service", "r1", "homeward-agent");
}

#[test]
fn station_unit_is_hardened_and_valid() {
    let text = std::fs::read_to_string(repo().join("deploy/systemd/homeward-station@.service"))
        .expect("unit");
    let unit = parse(&text);
    check_hardening(&unit);
    assert!(get(&unit, "Service", "StateDirectory").starts_with("homeward-station"));
    let exec = get(&unit, "Service", "ExecStart");
    assert!(exec.starts_with("/usr/local/bin/homeward-station run "));
    assert!(exec.contains("--station %i"));
    assert!(
        exec.contains("${STATE_DIRECTORY}"),
        "the log goes to the state directory"
    );
    check_flags(exec, "homeward-station", Some("run"));
    verify_with_systemd("homeward-station@.service", "dock1", "homeward-station");
}

#[test]
fn the_ship_script_builds_every_binary_the_units_run() {
    let script = repo().join("deploy/build-binaries.sh");
    let text = std::fs::read_to_string(&script).expect("deploy/build-binaries.sh");
    let syntax = std::process::Command::new("bash")
        .arg("-n")
        .arg(&script)
        .status()
        .expect("bash");
    assert!(syntax.success(), "deploy/build-binaries.sh parses");
    for unit in ["homeward-agent@.service", "homeward-station@.service"] {
        let u = parse(
            &std::fs::read_to_string(repo().join("deploy/systemd").join(unit)).expect("unit"),
        );
        let exec = get(&u, "Service", "ExecStart");
        let bin = exec
            .split_whitespace()
            .next()
            .and_then(|p| p.rsplit('/').next())
            .expect("a program");
        let stripped = text
            .lines()
            .find_map(|l| l.trim().strip_prefix("for bin in "))
            .is_some_and(|l| l.split([' ', ';']).any(|w| w == bin));
        assert!(
            text.contains(&format!("-p {bin}")) && stripped,
            "deploy/build-binaries.sh builds and strips {bin} (run by {unit})"
        );
    }
}
