//! Who may say what on the fleet's keys: Zenoh access-control rules keyed on the common name
//! of each node's TLS certificate, deny by default.
//!
//! Certificate names (`deploy/pki/make-certs.sh` makes them):
//!
//! | common name | node | may put / declare (ingress to the node holding the rules) |
//! |---|---|---|
//! | `agent.<r>` | robot `r`'s agent | `agent/<r>/**`, `robot/<r>/command`, the token `alive/agent/<r>` |
//! | `robot.<r>` | robot `r`'s stack (or simulator) | `robot/<r>/telemetry`, `robot/<r>/nominal`, `robot/<r>/path`, `sim/<r>/**` |
//! | `station.<s>` | station `s` | `station/<s>/**` (puts, the capacity queryable and its replies), the token `alive/station/<s>` |
//! | `dashboard.<d>` | a dashboard | nothing: subscribe and query only |
//! | `router.<n>` | a router | everything (it forwards the others' messages; it enforces these rules itself) |
//!
//! Every member may subscribe to, query and receive everything of the fleet. A node enforces
//! the rules on what reaches it over its own links: in a peer mesh every node must hold them;
//! behind a router, the router does (docs: deploy/OPERATIONS.md).

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use crate::ids::{FleetId, IdError, RobotId, StationId};
use crate::keys::fleet_root;

/// The fleet's members by role (`[access]` in every daemon's configuration). Ids are robot and
/// station ids; dashboards and routers any single-chunk name.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AccessSettings {
    /// Robot ids: each has an `agent.<r>` and a `robot.<r>` certificate.
    pub robots: Vec<String>,
    /// Station ids (`station.<s>`).
    pub stations: Vec<String>,
    /// Read-only dashboards (`dashboard.<d>`).
    pub dashboards: Vec<String>,
    /// Routers (`router.<n>`).
    pub routers: Vec<String>,
}

/// Why the settings cannot make rules; `field` names the list.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("access.{field}: {source}")]
pub struct AccessError {
    pub field: &'static str,
    #[source]
    pub source: IdError,
}

/// The message kinds of Zenoh's access control.
const READ: [&str; 4] = [
    "declare_subscriber",
    "declare_liveliness_subscriber",
    "liveliness_query",
    "query",
];
const ALL: [&str; 9] = [
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "reply",
    "declare_queryable",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
];

struct Rules {
    /// The fleet's key root.
    root: String,
    rules: Vec<Value>,
    subjects: Vec<Value>,
    policies: Vec<Value>,
    /// What every member may do: read the fleet's keys, send on them.
    member: Vec<String>,
}

impl Rules {
    fn new(root: String) -> Self {
        let mut r = Rules {
            rules: Vec::new(),
            subjects: Vec::new(),
            policies: Vec::new(),
            member: Vec::new(),
            root,
        };
        let all = r.all();
        let read = r.rule("read".into(), &READ, "ingress", all.clone());
        let send = r.rule("send".into(), &ALL, "egress", all);
        r.member = vec![read, send];
        r
    }

    /// Every key of the fleet.
    fn all(&self) -> Vec<String> {
        vec![format!("{}/**", self.root)]
    }

    /// `rest` under the fleet's root.
    fn key(&self, rest: &str) -> String {
        format!("{}/{rest}", self.root)
    }

    fn rule(&mut self, id: String, messages: &[&str], flow: &str, keys: Vec<String>) -> String {
        self.rules.push(json!({
            "id": id,
            "messages": messages,
            "flows": [flow],
            "permission": "allow",
            "key_exprs": keys,
        }));
        id
    }

    fn subject(&mut self, cn: &str, rules: Vec<String>) {
        let id = format!("cn:{cn}");
        self.subjects
            .push(json!({ "id": id, "cert_common_names": [cn] }));
        self.policies
            .push(json!({ "rules": rules, "subjects": [id] }));
    }

    /// A fleet member named `cn`: the member rules plus `own`.
    fn member(&mut self, cn: &str, own: Vec<String>) {
        let mut rules = self.member.clone();
        rules.extend(own);
        self.subject(cn, rules);
    }

    /// A robot's two members: its agent (its own keys, the command to its stack, its
    /// liveliness) and its robot stack (telemetry, nominal, path, the simulator's keys).
    fn robot(&mut self, robot: &RobotId) {
        let keys = vec![
            self.key(&format!("agent/{robot}/**")),
            self.key(&format!("robot/{robot}/command")),
        ];
        let put = self.rule(
            format!("agent.{robot}.put"),
            &["put", "delete"],
            "ingress",
            keys,
        );
        let keys = vec![self.key(&format!("alive/agent/{robot}"))];
        let token = self.rule(
            format!("agent.{robot}.token"),
            &["liveliness_token"],
            "ingress",
            keys,
        );
        self.member(&format!("agent.{robot}"), vec![put, token]);
        let keys = vec![
            self.key(&format!("robot/{robot}/telemetry")),
            self.key(&format!("robot/{robot}/nominal")),
            self.key(&format!("robot/{robot}/path")),
            self.key(&format!("sim/{robot}/**")),
        ];
        let put = self.rule(
            format!("robot.{robot}.put"),
            &["put", "delete"],
            "ingress",
            keys,
        );
        self.member(&format!("robot.{robot}"), vec![put]);
    }

    /// A station: its own keys, its queryables and its liveliness.
    fn station(&mut self, station: &StationId) {
        let own = vec![self.key(&format!("station/{station}/**"))];
        let put = self.rule(
            format!("station.{station}.put"),
            &["put", "delete", "declare_queryable", "reply"],
            "ingress",
            own,
        );
        let keys = vec![self.key(&format!("alive/station/{station}"))];
        let token = self.rule(
            format!("station.{station}.token"),
            &["liveliness_token"],
            "ingress",
            keys,
        );
        self.member(&format!("station.{station}"), vec![put, token]);
    }
}

fn check<T>(
    field: &'static str,
    names: &[String],
    make: impl Fn(&str) -> Result<T, IdError>,
) -> Result<Vec<T>, AccessError> {
    names
        .iter()
        .map(|n| make(n).map_err(|source| AccessError { field, source }))
        .collect()
}

impl AccessSettings {
    /// Checks every id.
    pub fn validate(&self) -> Result<(), AccessError> {
        self.access_control(&FleetId::new("f").map_err(|source| AccessError {
            field: "robots",
            source,
        })?)
        .map(|_| ())
    }

    /// The Zenoh `access_control` section for fleet `fleet`: deny by default, each member
    /// allowed exactly its own keys.
    pub fn access_control(&self, fleet: &FleetId) -> Result<Value, AccessError> {
        let robots = check("robots", &self.robots, |r| RobotId::new(r))?;
        let stations = check("stations", &self.stations, |s| StationId::new(s))?;
        // Dashboards and routers are names of the same shape.
        check("dashboards", &self.dashboards, |d| RobotId::new(d))?;
        check("routers", &self.routers, |n| RobotId::new(n))?;
        let mut r = Rules::new(fleet_root(fleet));
        for robot in &robots {
            r.robot(robot);
        }
        for station in &stations {
            r.station(station);
        }
        for d in &self.dashboards {
            r.member(&format!("dashboard.{d}"), Vec::new());
        }
        if !self.routers.is_empty() {
            let all = r.all();
            let forward = r.rule("router.forward".into(), &ALL, "ingress", all);
            for n in &self.routers {
                r.member(&format!("router.{n}"), vec![forward.clone()]);
            }
        }
        Ok(json!({
            "enabled": true,
            "default_permission": "deny",
            "rules": r.rules,
            "subjects": r.subjects,
            "policies": r.policies,
        }))
    }
}

/// The rules of `access`, if any, for the fleet named `fleet` (what a daemon puts in its
/// session settings); an error is `(field, reason)`, the field as the config spells it.
pub fn rules_for(
    access: Option<&AccessSettings>,
    fleet: &str,
) -> Result<Option<Value>, (String, String)> {
    let Some(access) = access else {
        return Ok(None);
    };
    let fleet = FleetId::new(fleet).map_err(|e| ("fleet".to_string(), e.to_string()))?;
    access
        .access_control(&fleet)
        .map(Some)
        .map_err(|e| (format!("access.{}", e.field), e.source.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings() -> AccessSettings {
        AccessSettings {
            robots: vec!["r1".into(), "r2".into()],
            stations: vec!["dock".into()],
            dashboards: vec!["ops".into()],
            routers: Vec::new(),
        }
    }

    fn allowed(acl: &Value, cn: &str, message: &str, flow: &str) -> Vec<String> {
        let subject = format!("cn:{cn}");
        let rules: Vec<&str> = acl["policies"]
            .as_array()
            .expect("policies")
            .iter()
            .filter(|p| p["subjects"][0] == subject.as_str())
            .flat_map(|p| p["rules"].as_array().expect("rules").iter())
            .filter_map(Value::as_str)
            .collect();
        acl["rules"]
            .as_array()
            .expect("rules")
            .iter()
            .filter(|r| rules.contains(&r["id"].as_str().unwrap_or("")))
            .filter(|r| {
                r["messages"]
                    .as_array()
                    .is_some_and(|m| m.iter().any(|x| x == message))
            })
            .filter(|r| r["flows"][0] == flow)
            .flat_map(|r| r["key_exprs"].as_array().expect("keys").iter())
            .filter_map(|k| k.as_str().map(str::to_owned))
            .collect()
    }

    #[test]
    fn each_member_may_put_only_its_own_keys() {
        let fleet = FleetId::new("lab").expect("id");
        let acl = settings().access_control(&fleet).expect("rules");
        assert_eq!(acl["default_permission"], "deny");
        let puts = allowed(&acl, "agent.r1", "put", "ingress");
        assert_eq!(
            puts,
            [
                "homeward/@v1/lab/agent/r1/**",
                "homeward/@v1/lab/robot/r1/command"
            ]
        );
        let stack = allowed(&acl, "robot.r1", "put", "ingress");
        assert!(stack.contains(&"homeward/@v1/lab/robot/r1/telemetry".to_owned()));
        assert!(!stack.iter().any(|k| k.contains("command")), "{stack:?}");
        assert_eq!(
            allowed(&acl, "station.dock", "reply", "ingress"),
            ["homeward/@v1/lab/station/dock/**"]
        );
        assert!(allowed(&acl, "dashboard.ops", "put", "ingress").is_empty());
        assert_eq!(
            allowed(&acl, "dashboard.ops", "declare_subscriber", "ingress"),
            ["homeward/@v1/lab/**"]
        );
        // Nobody else is a subject at all.
        assert!(allowed(&acl, "agent.r3", "declare_subscriber", "ingress").is_empty());
    }

    #[test]
    fn the_rules_are_a_zenoh_access_control_section() {
        let fleet = FleetId::new("lab").expect("id");
        let mut s = settings();
        s.routers.push("core".into());
        let acl = s.access_control(&fleet).expect("rules");
        let mut cfg = zenoh_free_check(&acl);
        cfg.sort();
        cfg.dedup();
        assert_eq!(cfg.len(), acl["rules"].as_array().map_or(0, Vec::len));
    }

    /// Rule ids are unique and every policy names existing rules and subjects.
    fn zenoh_free_check(acl: &Value) -> Vec<String> {
        let ids: Vec<String> = acl["rules"]
            .as_array()
            .expect("rules")
            .iter()
            .map(|r| r["id"].as_str().expect("id").to_owned())
            .collect();
        let subjects: Vec<&str> = acl["subjects"]
            .as_array()
            .expect("subjects")
            .iter()
            .filter_map(|s| s["id"].as_str())
            .collect();
        for p in acl["policies"].as_array().expect("policies") {
            for r in p["rules"].as_array().expect("rules") {
                assert!(ids.iter().any(|i| r == i.as_str()), "{r}");
            }
            for s in p["subjects"].as_array().expect("subjects") {
                assert!(subjects.iter().any(|i| s == *i), "{s}");
            }
        }
        ids
    }

    #[test]
    fn bad_ids_are_named() {
        let s = AccessSettings {
            stations: vec!["a/b".into()],
            ..AccessSettings::default()
        };
        let e = s.validate().expect_err("bad id");
        assert_eq!(e.field, "stations");
    }
}
