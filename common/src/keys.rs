//! The Zenoh key expressions of Homeward (docs/keys.md), built from typed ids.
//!
//! Every key lives under `homeward/@v1/<fleet>/` ([`SCHEMA_ROOT`] then the fleet id). `@v1` is a
//! *verbatim* chunk: Zenoh's `*` and `**` never match a chunk that starts with `@`, so a
//! subscriber to `homeward/**` or `homeward/*/…` sees nothing of v1, and a future `@v2` fleet can
//! share a router with v1 processes without either one ever decoding the other's messages. To
//! see v1 traffic a subscriber names `@v1` explicitly, e.g. [`everything`].
//!
//! Because ids are validated single chunks ([`crate::ids`]), every key built here is a canonical
//! Zenoh key expression, and no id can inject a wildcard or an extra chunk.
//!
//! | key (after `homeward/@v1/<fleet>/`) | builder | subscribe to all | written by | payload |
//! |---|---|---|---|---|
//! | `agent/<robot>/estimate` | [`estimate`] | [`estimates_all`] | agent, at the gossip rate | postcard [`Estimate`](crate::wire::Estimate), schema version first |
//! | `agent/<robot>/status` | [`agent_status`] | [`agent_status_all`] | agent, ~1 Hz | JSON dashboard status |
//! | `robot/<robot>/telemetry` | [`telemetry`] | [`telemetry_all`] | robot stack (or a simulated robot) | JSON [`Telemetry`](crate::wire::Telemetry) |
//! | `robot/<robot>/nominal` | [`nominal`] | – | mission controller | JSON [`Nominal`](crate::wire::Nominal) |
//! | `robot/<robot>/command` | [`command`] | – | agent | JSON [`Command`](crate::wire::Command) |
//! | `robot/<robot>/path` | [`path`] | – | path planner (FW2) | JSON [`PathMsg`](crate::wire::PathMsg) |
//! | `sim/<robot>/status` | [`sim_status`] | [`sim_status_all`] | a simulated robot, ~1 Hz | JSON ground truth of the simulation (true voltage, charges, command expiry) |
//! | `station/<station>/status` | [`station_status`] | [`station_status_all`] | station, ~1 Hz | JSON occupancy, arrival log, separation errors, capacity |
//! | `station/<station>/events` | [`station_events`] | [`station_events_all`] | station, on each event | JSON station event (arrival, departure, conflict) |
//! | `station/<station>/capacity` | [`station_capacity`] | [`station_capacity_all`] | station (queryable) | JSON capacity report |
//! | `alive/agent/<robot>` | [`alive_agent`] | [`alive_agents_all`] | each agent (liveliness token) | none (membership) |
//! | `alive/station/<station>` | [`alive_station`] | [`alive_stations_all`] | each station (liveliness token) | none (membership) |
//! | `**` | [`everything`] | – | – | every key of the fleet (monitoring) |
//!
//! Subscribers that receive keys from a wildcard recover the id with
//! [`parse_robot_from_estimate_key`], [`parse_robot_from_agent_status_key`],
//! [`parse_robot_from_alive_key`], [`parse_station_from_alive_key`] and
//! [`parse_station_from_status_key`]; they return `None` for any key that is not exactly of the
//! expected shape in the expected fleet.

use crate::ids::{FleetId, RobotId, StationId};

/// The root of every Homeward v1 key: `homeward/@v1`. Bump the verbatim chunk together with
/// [`ESTIMATE_SCHEMA_VERSION`](crate::wire::ESTIMATE_SCHEMA_VERSION) on a breaking change.
pub const SCHEMA_ROOT: &str = "homeward/@v1";

/// `homeward/@v1/<fleet>`: the prefix of every key of one fleet (no trailing `/`).
pub fn fleet_root(fleet: &FleetId) -> String {
    format!("{SCHEMA_ROOT}/{fleet}")
}

fn key(fleet: &FleetId, rest: &[&str]) -> String {
    let mut k = fleet_root(fleet);
    for chunk in rest {
        k.push('/');
        k.push_str(chunk);
    }
    k
}

/// `homeward/@v1/<fleet>/agent/<robot>/estimate`: the robot's gossiped arrival estimate
/// (postcard [`Estimate`](crate::wire::Estimate)).
pub fn estimate(fleet: &FleetId, robot: &RobotId) -> String {
    key(fleet, &["agent", robot.as_str(), "estimate"])
}

/// `homeward/@v1/<fleet>/agent/*/estimate`: every agent's estimate.
pub fn estimates_all(fleet: &FleetId) -> String {
    key(fleet, &["agent", "*", "estimate"])
}

/// `homeward/@v1/<fleet>/agent/<robot>/status`: the agent's JSON dashboard status (~1 Hz).
pub fn agent_status(fleet: &FleetId, robot: &RobotId) -> String {
    key(fleet, &["agent", robot.as_str(), "status"])
}

/// `homeward/@v1/<fleet>/agent/*/status`: every agent's status.
pub fn agent_status_all(fleet: &FleetId) -> String {
    key(fleet, &["agent", "*", "status"])
}

/// `homeward/@v1/<fleet>/robot/<robot>/telemetry`: JSON [`Telemetry`](crate::wire::Telemetry)
/// from the robot stack (or a simulated robot).
pub fn telemetry(fleet: &FleetId, robot: &RobotId) -> String {
    key(fleet, &["robot", robot.as_str(), "telemetry"])
}

/// `homeward/@v1/<fleet>/robot/*/telemetry`: every robot's telemetry (recorders, dashboards).
pub fn telemetry_all(fleet: &FleetId) -> String {
    key(fleet, &["robot", "*", "telemetry"])
}

/// The robot of a telemetry key `homeward/@v1/<fleet>/robot/<robot>/telemetry`.
pub fn parse_robot_from_telemetry_key(fleet: &FleetId, key: &str) -> Option<RobotId> {
    match chunks_in_fleet(fleet, key)?.as_slice() {
        ["robot", robot, "telemetry"] => RobotId::new(*robot).ok(),
        _ => None,
    }
}

/// `homeward/@v1/<fleet>/robot/<robot>/nominal`: JSON [`Nominal`](crate::wire::Nominal) command
/// from the mission controller.
pub fn nominal(fleet: &FleetId, robot: &RobotId) -> String {
    key(fleet, &["robot", robot.as_str(), "nominal"])
}

/// `homeward/@v1/<fleet>/robot/<robot>/command`: JSON safe [`Command`](crate::wire::Command)
/// written by the agent.
pub fn command(fleet: &FleetId, robot: &RobotId) -> String {
    key(fleet, &["robot", robot.as_str(), "command"])
}

/// `homeward/@v1/<fleet>/robot/<robot>/path`: JSON [`PathMsg`](crate::wire::PathMsg) from the
/// path planner (FW2).
pub fn path(fleet: &FleetId, robot: &RobotId) -> String {
    key(fleet, &["robot", robot.as_str(), "path"])
}

/// `homeward/@v1/<fleet>/sim/<robot>/status`: a simulated robot's JSON ground truth (~1 Hz).
pub fn sim_status(fleet: &FleetId, robot: &RobotId) -> String {
    key(fleet, &["sim", robot.as_str(), "status"])
}

/// `homeward/@v1/<fleet>/sim/*/status`: every simulated robot's ground truth.
pub fn sim_status_all(fleet: &FleetId) -> String {
    key(fleet, &["sim", "*", "status"])
}

/// The robot of a simulated robot's status key `homeward/@v1/<fleet>/sim/<robot>/status`.
pub fn parse_robot_from_sim_status_key(fleet: &FleetId, key: &str) -> Option<RobotId> {
    match chunks_in_fleet(fleet, key)?.as_slice() {
        ["sim", robot, "status"] => RobotId::new(*robot).ok(),
        _ => None,
    }
}

/// `homeward/@v1/<fleet>/station/<station>/status`: the station's JSON status feed (~1 Hz).
pub fn station_status(fleet: &FleetId, station: &StationId) -> String {
    key(fleet, &["station", station.as_str(), "status"])
}

/// `homeward/@v1/<fleet>/station/*/status`: every station's status.
pub fn station_status_all(fleet: &FleetId) -> String {
    key(fleet, &["station", "*", "status"])
}

/// `homeward/@v1/<fleet>/station/<station>/events`: the station's JSON event stream
/// (arrivals, departures, conflicts), one message per event.
pub fn station_events(fleet: &FleetId, station: &StationId) -> String {
    key(fleet, &["station", station.as_str(), "events"])
}

/// `homeward/@v1/<fleet>/station/*/events`: every station's events.
pub fn station_events_all(fleet: &FleetId) -> String {
    key(fleet, &["station", "*", "events"])
}

/// `homeward/@v1/<fleet>/station/<station>/capacity`: the station's capacity queryable
/// (JSON report).
pub fn station_capacity(fleet: &FleetId, station: &StationId) -> String {
    key(fleet, &["station", station.as_str(), "capacity"])
}

/// `homeward/@v1/<fleet>/station/*/capacity`: query every station's capacity at once.
pub fn station_capacity_all(fleet: &FleetId) -> String {
    key(fleet, &["station", "*", "capacity"])
}

/// `homeward/@v1/<fleet>/alive/agent/<robot>`: the agent's liveliness token.
pub fn alive_agent(fleet: &FleetId, robot: &RobotId) -> String {
    key(fleet, &["alive", "agent", robot.as_str()])
}

/// `homeward/@v1/<fleet>/alive/agent/*`: every agent's liveliness token.
pub fn alive_agents_all(fleet: &FleetId) -> String {
    key(fleet, &["alive", "agent", "*"])
}

/// `homeward/@v1/<fleet>/alive/station/<station>`: the station's liveliness token.
pub fn alive_station(fleet: &FleetId, station: &StationId) -> String {
    key(fleet, &["alive", "station", station.as_str()])
}

/// `homeward/@v1/<fleet>/alive/station/*`: every station's liveliness token.
pub fn alive_stations_all(fleet: &FleetId) -> String {
    key(fleet, &["alive", "station", "*"])
}

/// `homeward/@v1/<fleet>/**`: every key of the fleet (monitoring, recording).
pub fn everything(fleet: &FleetId) -> String {
    key(fleet, &["**"])
}

/// Splits `key` into its chunks after `homeward/@v1/<fleet>/`, or `None` if it is not under
/// that prefix.
fn chunks_in_fleet<'k>(fleet: &FleetId, key: &'k str) -> Option<Vec<&'k str>> {
    let rest = key
        .strip_prefix(SCHEMA_ROOT)?
        .strip_prefix('/')?
        .strip_prefix(fleet.as_str())?
        .strip_prefix('/')?;
    Some(rest.split('/').collect())
}

/// The robot of an estimate key `homeward/@v1/<fleet>/agent/<robot>/estimate`; `None` if the key
/// is of another fleet, another shape, or carries an invalid id.
pub fn parse_robot_from_estimate_key(fleet: &FleetId, key: &str) -> Option<RobotId> {
    match chunks_in_fleet(fleet, key)?.as_slice() {
        ["agent", robot, "estimate"] => RobotId::new(*robot).ok(),
        _ => None,
    }
}

/// The robot of an agent status key `homeward/@v1/<fleet>/agent/<robot>/status`; `None` if the
/// key is of another fleet, another shape, or carries an invalid id.
pub fn parse_robot_from_agent_status_key(fleet: &FleetId, key: &str) -> Option<RobotId> {
    match chunks_in_fleet(fleet, key)?.as_slice() {
        ["agent", robot, "status"] => RobotId::new(*robot).ok(),
        _ => None,
    }
}

/// The robot of a liveliness key `homeward/@v1/<fleet>/alive/agent/<robot>`; `None` if the key
/// is of another fleet, another shape, or carries an invalid id.
pub fn parse_robot_from_alive_key(fleet: &FleetId, key: &str) -> Option<RobotId> {
    match chunks_in_fleet(fleet, key)?.as_slice() {
        ["alive", "agent", robot] => RobotId::new(*robot).ok(),
        _ => None,
    }
}

/// The station of a liveliness key `homeward/@v1/<fleet>/alive/station/<station>`; `None` if the
/// key is of another fleet, another shape, or carries an invalid id.
pub fn parse_station_from_alive_key(fleet: &FleetId, key: &str) -> Option<StationId> {
    match chunks_in_fleet(fleet, key)?.as_slice() {
        ["alive", "station", station] => StationId::new(*station).ok(),
        _ => None,
    }
}

/// The station of a status key `homeward/@v1/<fleet>/station/<station>/status`; `None` if the
/// key is of another fleet, another shape, or carries an invalid id.
pub fn parse_station_from_status_key(fleet: &FleetId, key: &str) -> Option<StationId> {
    match chunks_in_fleet(fleet, key)?.as_slice() {
        ["station", station, "status"] => StationId::new(*station).ok(),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn f() -> FleetId {
        FleetId::new("lab").expect("valid fleet")
    }
    fn r() -> RobotId {
        RobotId::new("r-1").expect("valid robot")
    }
    fn s() -> StationId {
        StationId::new("dock.A").expect("valid station")
    }

    #[test]
    fn builders_produce_the_documented_keys() {
        let (f, r, s) = (f(), r(), s());
        let cases: Vec<(String, &str)> = vec![
            (fleet_root(&f), "homeward/@v1/lab"),
            (estimate(&f, &r), "homeward/@v1/lab/agent/r-1/estimate"),
            (estimates_all(&f), "homeward/@v1/lab/agent/*/estimate"),
            (agent_status(&f, &r), "homeward/@v1/lab/agent/r-1/status"),
            (agent_status_all(&f), "homeward/@v1/lab/agent/*/status"),
            (telemetry(&f, &r), "homeward/@v1/lab/robot/r-1/telemetry"),
            (telemetry_all(&f), "homeward/@v1/lab/robot/*/telemetry"),
            (nominal(&f, &r), "homeward/@v1/lab/robot/r-1/nominal"),
            (command(&f, &r), "homeward/@v1/lab/robot/r-1/command"),
            (path(&f, &r), "homeward/@v1/lab/robot/r-1/path"),
            (sim_status(&f, &r), "homeward/@v1/lab/sim/r-1/status"),
            (sim_status_all(&f), "homeward/@v1/lab/sim/*/status"),
            (
                station_status(&f, &s),
                "homeward/@v1/lab/station/dock.A/status",
            ),
            (station_status_all(&f), "homeward/@v1/lab/station/*/status"),
            (
                station_events(&f, &s),
                "homeward/@v1/lab/station/dock.A/events",
            ),
            (station_events_all(&f), "homeward/@v1/lab/station/*/events"),
            (
                station_capacity(&f, &s),
                "homeward/@v1/lab/station/dock.A/capacity",
            ),
            (
                station_capacity_all(&f),
                "homeward/@v1/lab/station/*/capacity",
            ),
            (alive_agent(&f, &r), "homeward/@v1/lab/alive/agent/r-1"),
            (alive_agents_all(&f), "homeward/@v1/lab/alive/agent/*"),
            (
                alive_station(&f, &s),
                "homeward/@v1/lab/alive/station/dock.A",
            ),
            (alive_stations_all(&f), "homeward/@v1/lab/alive/station/*"),
            (everything(&f), "homeward/@v1/lab/**"),
        ];
        for (built, expected) in cases {
            assert_eq!(built, expected);
            assert!(built.starts_with(SCHEMA_ROOT));
            // Canonical shape: no empty chunk, no trailing slash.
            assert!(built.split('/').all(|c| !c.is_empty()), "{built}");
        }
    }

    #[test]
    fn parsers_invert_builders() {
        let f = f();
        for name in ["r-1", "a", "R2.d2", "x_y", &"9".repeat(64)] {
            let r = RobotId::new(name).expect("valid robot");
            let st = StationId::new(name).expect("valid station");
            assert_eq!(
                parse_robot_from_estimate_key(&f, &estimate(&f, &r)),
                Some(r.clone())
            );
            assert_eq!(
                parse_robot_from_agent_status_key(&f, &agent_status(&f, &r)),
                Some(r.clone())
            );
            assert_eq!(
                parse_robot_from_alive_key(&f, &alive_agent(&f, &r)),
                Some(r.clone())
            );
            assert_eq!(
                parse_robot_from_sim_status_key(&f, &sim_status(&f, &r)),
                Some(r.clone())
            );
            assert_eq!(
                parse_robot_from_telemetry_key(&f, &telemetry(&f, &r)),
                Some(r.clone())
            );
            assert_eq!(
                parse_station_from_alive_key(&f, &alive_station(&f, &st)),
                Some(st.clone())
            );
            assert_eq!(
                parse_station_from_status_key(&f, &station_status(&f, &st)),
                Some(st)
            );
        }
    }

    #[test]
    fn parsers_refuse_other_fleets_and_malformed_keys() {
        let (f, r, s) = (f(), r(), s());
        let other = FleetId::new("lab2").expect("valid fleet");
        let prefix_of = FleetId::new("la").expect("valid fleet");
        for fl in [&other, &prefix_of] {
            assert_eq!(parse_robot_from_estimate_key(fl, &estimate(&f, &r)), None);
            assert_eq!(
                parse_robot_from_agent_status_key(fl, &agent_status(&f, &r)),
                None
            );
            assert_eq!(parse_robot_from_alive_key(fl, &alive_agent(&f, &r)), None);
            assert_eq!(
                parse_station_from_alive_key(fl, &alive_station(&f, &s)),
                None
            );
            assert_eq!(
                parse_station_from_status_key(fl, &station_status(&f, &s)),
                None
            );
        }
        let bad_estimate_keys = [
            "",
            "homeward",
            "homeward/@v1/lab",
            "homeward/@v1/lab/",
            "homeward/@v2/lab/agent/r-1/estimate",
            "homeward/v1/lab/agent/r-1/estimate",
            "homeward/@v1lab/agent/r-1/estimate",
            "homeward/@v1/lab/agent/r-1/status",
            "homeward/@v1/lab/agent/r-1/estimate/",
            "homeward/@v1/lab/agent/r-1/estimate/x",
            "homeward/@v1/lab/agent//estimate",
            "homeward/@v1/lab/agent/*/estimate",
            "homeward/@v1/lab/agent/.r/estimate",
            "homeward/@v1/lab/agent/a/b/estimate",
            "homeward/@v1/lab/robot/r-1/estimate",
            "/homeward/@v1/lab/agent/r-1/estimate",
            "homeward/@v1/lab/alive/agent/r-1",
        ];
        for k in bad_estimate_keys {
            assert_eq!(parse_robot_from_estimate_key(&f, k), None, "{k}");
        }
        for k in [
            "homeward/@v1/lab/alive/agent",
            "homeward/@v1/lab/alive/agent/",
            "homeward/@v1/lab/alive/agent/*",
            "homeward/@v1/lab/alive/agent/r-1/x",
            "homeward/@v1/lab/alive/station/r-1",
            "homeward/@v1/lab/agent/r-1/estimate",
        ] {
            assert_eq!(parse_robot_from_alive_key(&f, k), None, "{k}");
        }
        for k in [
            "homeward/@v1/lab/alive/station",
            "homeward/@v1/lab/alive/station/$*",
            "homeward/@v1/lab/alive/agent/dock.A",
            "homeward/@v1/lab/station/dock.A/status",
        ] {
            assert_eq!(parse_station_from_alive_key(&f, k), None, "{k}");
        }
        assert_eq!(
            parse_station_from_status_key(&f, "homeward/@v1/lab/station/dock.A/events"),
            None
        );
        assert_eq!(
            parse_robot_from_agent_status_key(&f, "homeward/@v1/lab/agent/r-1/estimate"),
            None
        );
    }
}
