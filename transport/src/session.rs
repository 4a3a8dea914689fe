//! Opening a Zenoh session from typed settings.
//!
//! Order of application: the JSON5 file (`config_file`, or Zenoh's defaults) → the typed
//! settings below → the `KEY:VALUE` overrides (like `zenohd --cfg`), last wins. The defaults
//! follow what was measured with Zenoh 1.10 (docs/architecture.md, "Topology"): peer mode, gossip scouting on, multicast scouting **off**, listen
//! on `tcp/127.0.0.1:0` unless told otherwise.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::config::ConfigError;
use crate::security::{self, TlsSettings};
use crate::TransportError;

/// Zenoh session mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ZenohMode {
    /// A peer: talks to other peers directly (gossip builds the mesh from one seed).
    Peer,
    /// A client of a router (or peer): the scalable layout for large fleets.
    Client,
    /// A router (`homeward-station router`): forwards for its clients.
    Router,
}

impl ZenohMode {
    fn as_str(self) -> &'static str {
        match self {
            ZenohMode::Peer => "peer",
            ZenohMode::Client => "client",
            ZenohMode::Router => "router",
        }
    }
}

/// Zenoh settings shared by every daemon's configuration (`[zenoh]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ZenohSettings {
    /// `"peer"`, `"client"` or `"router"` (the router subcommand only). Default `"peer"`. Env `HOMEWARD_ZENOH__MODE`.
    pub mode: ZenohMode,
    /// Endpoints to listen on, e.g. `["tcp/127.0.0.1:7450"]`. Empty (the default): the
    /// file's, or `tcp/127.0.0.1:0` (any free loopback port) without a file — use a named
    /// interface in production. Flag `--listen` (repeatable, replaces the list).
    pub listen: Vec<String>,
    /// Endpoints to connect to (seeds: the station, a router, or any peer). Default empty.
    /// Flag `--connect` (repeatable, replaces the list).
    pub connect: Vec<String>,
    /// Multicast scouting (`scouting/multicast/enabled`). Default `false`: give a seed.
    pub multicast_scouting: bool,
    /// Gossip scouting (`scouting/gossip/enabled`). Default `true`; since Zenoh 1.9 a star
    /// of peers delivers nothing peer-to-peer without it.
    pub gossip_scouting: bool,
    /// ms, link lease (`transport/link/tx/lease`): a frozen or partitioned peer leaves the
    /// others' liveliness after about this long. Unset (default): Zenoh's 10 000 ms.
    pub lease_ms: Option<u64>,
    /// A Zenoh JSON5 configuration file applied first. Default none. Flag `--zenoh-config`.
    pub config_file: Option<PathBuf>,
    /// `KEY:VALUE` overrides applied last, VALUE in JSON5, e.g.
    /// `transport/link/tx/lease:2000`. Default empty. Flag `--zenoh-cfg` (repeatable, appends).
    pub overrides: Vec<String>,
    /// Mutual TLS with the fleet CA (`[zenoh.tls]`: `ca`, `cert`, `key`, `verify_name`).
    /// Default none (plain TCP, for a closed lab network). With it every endpoint must be
    /// `quic/` (TLS 1.3 inside QUIC).
    pub tls: Option<TlsSettings>,
    /// bytes, the largest message this node reassembles
    /// (`transport/link/rx/max_message_size`); ≥ 65 536. Default 1 MiB: an estimate is about
    /// 100 bytes, robot I/O a few KB, a path a few tens of KB.
    pub max_message_bytes: u64,
    /// Zenoh's `access_control` section (deny by default, rules on certificate names), built
    /// by the daemon from its `[access]` settings; needs [`ZenohSettings::tls`]. Not a
    /// configuration field of its own.
    #[serde(skip)]
    pub access_control: Option<serde_json::Value>,
}

/// The default of [`ZenohSettings::max_message_bytes`].
pub const DEFAULT_MAX_MESSAGE_BYTES: u64 = 1 << 20;

impl Default for ZenohSettings {
    fn default() -> Self {
        Self {
            mode: ZenohMode::Peer,
            listen: Vec::new(),
            connect: Vec::new(),
            multicast_scouting: false,
            gossip_scouting: true,
            lease_ms: None,
            config_file: None,
            overrides: Vec::new(),
            tls: None,
            max_message_bytes: DEFAULT_MAX_MESSAGE_BYTES,
            access_control: None,
        }
    }
}

/// The default listen endpoint when neither the settings nor a file give one.
pub const DEFAULT_LISTEN: &str = "tcp/127.0.0.1:0";
/// The same with `[zenoh.tls]`.
pub const DEFAULT_LISTEN_TLS: &str = "quic/127.0.0.1:0";

impl ZenohSettings {
    /// These settings with Zenoh's `access_control` from a daemon's access rules; an error
    /// names the field (`(field, reason)`) and is a configuration error.
    pub fn with_access_control(
        &self,
        rules: Result<Option<serde_json::Value>, (String, String)>,
    ) -> Result<Self, ConfigError> {
        let access_control =
            rules.map_err(|(field, reason)| ConfigError::invalid(field, reason))?;
        Ok(Self {
            access_control,
            ..self.clone()
        })
    }

    /// Syntactic checks that need no Zenoh: endpoints look like `proto/address`, overrides
    /// like `KEY:VALUE`, the lease is positive. `prefix` names the section (e.g. `"zenoh"`).
    /// [`ZenohSettings::to_config`] does the full check.
    pub fn validate(&self, prefix: &str) -> Result<(), ConfigError> {
        for (name, list) in [("listen", &self.listen), ("connect", &self.connect)] {
            for ep in list {
                if ep.parse::<zenoh::config::EndPoint>().is_err() {
                    return Err(ConfigError::invalid(
                        format!("{prefix}.{name}"),
                        format!("`{ep}` is not a Zenoh endpoint such as `tcp/127.0.0.1:7450`"),
                    ));
                }
            }
        }
        for o in &self.overrides {
            if split_override(o).is_none() {
                return Err(ConfigError::invalid(
                    format!("{prefix}.overrides"),
                    format!("`{o}` is not `KEY:VALUE` (e.g. `scouting/multicast/enabled:false`)"),
                ));
            }
        }
        if self.lease_ms == Some(0) {
            return Err(ConfigError::invalid(
                format!("{prefix}.lease_ms"),
                "must be > 0",
            ));
        }
        if self.max_message_bytes < 65_536 {
            return Err(ConfigError::invalid(
                format!("{prefix}.max_message_bytes"),
                format!("must be >= 65536, got {}", self.max_message_bytes),
            ));
        }
        if let Some(tls) = &self.tls {
            security::check_files(tls).map_err(|e| ConfigError::invalid(e.field, e.reason))?;
        }
        // The whole configuration, as the session would get it: what this build cannot
        // enforce is refused here, at start-up, naming the setting.
        match self.to_config() {
            Ok(_) => Ok(()),
            Err(TransportError::Unenforceable(e)) => Err(ConfigError::invalid(e.field, e.reason)),
            Err(e) => Err(ConfigError::invalid(prefix, e.to_string())),
        }
    }

    /// The Zenoh configuration these settings describe.
    pub fn to_config(&self) -> Result<zenoh::Config, TransportError> {
        let mut cfg = match &self.config_file {
            Some(path) => {
                zenoh::Config::from_file(path).map_err(|e| TransportError::ConfigFile {
                    path: path.display().to_string(),
                    reason: e.to_string(),
                })?
            }
            None => zenoh::Config::default(),
        };
        let mut set = |key: &str, value: String| {
            cfg.insert_json5(key, &value)
                .map_err(|e| TransportError::ConfigValue {
                    key: key.to_owned(),
                    reason: format!("{e} (value `{value}`)"),
                })
        };
        set("mode", json(self.mode.as_str()))?;
        if !self.listen.is_empty() {
            set("listen/endpoints", json(&self.listen))?;
        } else if self.config_file.is_none() {
            let default = if self.tls.is_some() {
                DEFAULT_LISTEN_TLS
            } else {
                DEFAULT_LISTEN
            };
            set("listen/endpoints", json([default]))?;
        }
        set(
            "transport/link/rx/max_message_size",
            json(self.max_message_bytes),
        )?;
        if let Some(tls) = &self.tls {
            for (key, value) in security::tls_config(tls) {
                set(key, value)?;
            }
        }
        if let Some(acl) = &self.access_control {
            if self.tls.is_none() {
                return Err(security::Unenforceable {
                    field: "access".into(),
                    reason: "access rules name certificates: they need [zenoh.tls]".into(),
                }
                .into());
            }
            set("access_control", acl.to_string())?;
        }
        if !self.connect.is_empty() {
            set("connect/endpoints", json(&self.connect))?;
        }
        set("scouting/multicast/enabled", json(self.multicast_scouting))?;
        set("scouting/gossip/enabled", json(self.gossip_scouting))?;
        if let Some(lease) = self.lease_ms {
            set("transport/link/tx/lease", json(lease))?;
        }
        for o in &self.overrides {
            let Some((key, value)) = split_override(o) else {
                return Err(TransportError::ConfigValue {
                    key: o.clone(),
                    reason: "expected KEY:VALUE".to_owned(),
                });
            };
            set(key, value.to_owned())?;
        }
        let tls = self.tls.is_some();
        for which in ["listen", "connect"] {
            let eps = security::endpoints(&cfg, &format!("{which}/endpoints"));
            security::check_endpoints(which, &eps, tls)?;
        }
        security::check_unsupported(&cfg)?;
        Ok(cfg)
    }
}

fn json(v: impl Serialize) -> String {
    serde_json::to_string(&v).unwrap_or_else(|_| "null".to_owned())
}

/// `KEY:VALUE` split at the first `:` (values such as endpoints contain `:` themselves).
fn split_override(s: &str) -> Option<(&str, &str)> {
    let (k, v) = s.split_once(':')?;
    let (k, v) = (k.trim(), v.trim());
    (!k.is_empty() && !v.is_empty()).then_some((k, v))
}

/// Opens a session with `settings`.
pub async fn open(settings: &ZenohSettings) -> Result<zenoh::Session, TransportError> {
    let cfg = settings.to_config()?;
    tracing::debug!(mode = settings.mode.as_str(), listen = ?settings.listen, connect = ?settings.connect, "opening zenoh session");
    zenoh::open(cfg)
        .await
        .map_err(|e| TransportError::Open(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_listen_on_loopback_with_multicast_off() {
        let cfg = ZenohSettings::default().to_config().expect("config");
        assert_eq!(
            cfg.get_json("scouting/multicast/enabled").expect("key"),
            "false"
        );
        assert!(cfg
            .get_json("listen/endpoints")
            .expect("key")
            .contains("tcp/127.0.0.1:0"));
        assert_eq!(cfg.get_json("mode").expect("key"), "\"peer\"");
    }

    #[test]
    fn overrides_come_last() {
        let s = ZenohSettings {
            connect: vec!["tcp/127.0.0.1:7451".into()],
            overrides: vec![
                "scouting/multicast/enabled:true".into(),
                "transport/link/tx/lease:2000".into(),
            ],
            ..ZenohSettings::default()
        };
        s.validate("zenoh").expect("valid");
        let cfg = s.to_config().expect("config");
        assert_eq!(
            cfg.get_json("scouting/multicast/enabled").expect("key"),
            "true"
        );
        assert_eq!(
            cfg.get_json("transport/link/tx/lease").expect("key"),
            "2000"
        );
        assert!(cfg
            .get_json("connect/endpoints")
            .expect("key")
            .contains("7451"));
    }

    #[test]
    fn bad_values_are_named() {
        let s = ZenohSettings {
            listen: vec!["not an endpoint".into()],
            ..ZenohSettings::default()
        };
        let e = s.validate("zenoh").expect_err("endpoint");
        assert!(e.to_string().contains("zenoh.listen"), "{e}");
        let s = ZenohSettings {
            overrides: vec!["no-colon".into()],
            ..ZenohSettings::default()
        };
        assert!(s.validate("zenoh").is_err());
        let s = ZenohSettings {
            overrides: vec!["nonexistent/key:1".into()],
            ..ZenohSettings::default()
        };
        let e = s.to_config().expect_err("unknown zenoh key");
        assert!(e.to_string().contains("nonexistent/key"), "{e}");
    }
}
