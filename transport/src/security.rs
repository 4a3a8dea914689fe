//! What secures a session, and refusing what this build cannot secure.
//!
//! * **Mutual TLS** (`[zenoh.tls]`): every link is QUIC, whose handshake is TLS 1.3, and both
//!   sides present a certificate signed by the fleet CA (Zenoh's `transport/link/tls` settings,
//!   which its QUIC link reads, with `enable_mtls` on both the listening and the connecting
//!   side). With it, every endpoint must be `quic/…`; without it, a `quic/` endpoint is refused
//!   (it would fail at open, far from the setting).
//! * **Not Zenoh's `tls/` link**: in Zenoh 1.10.2 it reads and writes one rustls connection
//!   from two tasks at once (Zenoh issue #2557), which corrupts it; it aborted our router and
//!   agents. QUIC gives each direction a stream of its own. A `tls/` endpoint is refused,
//!   saying so.
//! * **Fail closed**: Zenoh accepts and silently ignores settings for features this build does
//!   not have (user/password authentication, other link protocols); the final configuration is
//!   checked for them and any such setting is a start-up error naming it.
//! * **Message size**: `transport/link/rx/max_message_size` bounds what one message may make a
//!   receiver reassemble (Zenoh's default is 1 GiB).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// Mutual TLS with the fleet CA (`[zenoh.tls]`). Paths to PEM files.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TlsSettings {
    /// The fleet CA certificate: a peer must present a certificate it signed.
    pub ca: PathBuf,
    /// This node's certificate, signed by the CA (its CN names the node, e.g. `agent.r1`).
    pub cert: PathBuf,
    /// The certificate's private key (PKCS#8 or SEC1 PEM).
    pub key: PathBuf,
    /// Check that the certificate of the node we connect to names the address we dialled (its
    /// subjectAltName). Default true; false only where nodes are reached by addresses their
    /// certificates cannot list.
    #[serde(default = "yes")]
    pub verify_name: bool,
}

fn yes() -> bool {
    true
}

/// Link protocols this build implements: plain TCP, and QUIC for mutual TLS.
pub const PROTOCOLS: [&str; 2] = ["tcp", "quic"];

/// The link protocol of a secured fleet.
pub const SECURE_PROTOCOL: &str = "quic";

/// Why `tls/` endpoints are refused.
const TLS_LINK_UNSOUND: &str = "Zenoh 1.10.2's tls/ link is unsound (Zenoh issue #2557: it \
     corrupts its connection under load and aborted nodes in our tests); use quic/ with \
     [zenoh.tls], mutual TLS 1.3 over UDP";

/// Zenoh settings this build does not implement, with what to use instead. Zenoh would accept
/// and ignore them.
pub const UNSUPPORTED: [(&str, &str); 3] = [
    (
        "transport/auth/usrpwd/user",
        "this build has no user/password authentication; use [zenoh.tls] (mutual TLS)",
    ),
    (
        "transport/auth/usrpwd/password",
        "this build has no user/password authentication; use [zenoh.tls] (mutual TLS)",
    ),
    (
        "transport/auth/usrpwd/dictionary_file",
        "this build has no user/password authentication; use [zenoh.tls] (mutual TLS)",
    ),
];

/// Why a security setting cannot be honoured; `field` names it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct Unenforceable {
    pub field: String,
    pub reason: String,
}

fn unenforceable(field: impl Into<String>, reason: impl Into<String>) -> Unenforceable {
    Unenforceable {
        field: field.into(),
        reason: reason.into(),
    }
}

/// The protocol of an endpoint string (`tcp/127.0.0.1:7450` → `tcp`).
fn protocol(endpoint: &str) -> &str {
    endpoint.split('/').next().unwrap_or("")
}

/// Checks the endpoints of the final configuration: known protocols only, all `quic/` with
/// TLS and none without. `which` is `listen` or `connect`.
pub fn check_endpoints(which: &str, endpoints: &[String], tls: bool) -> Result<(), Unenforceable> {
    for ep in endpoints {
        let p = protocol(ep);
        if p == "tls" {
            return Err(unenforceable(
                format!("zenoh.{which}"),
                format!("`{ep}`: {TLS_LINK_UNSOUND}"),
            ));
        }
        if !PROTOCOLS.contains(&p) {
            return Err(unenforceable(
                format!("zenoh.{which}"),
                format!("`{ep}`: this build implements tcp/ and quic/ endpoints only"),
            ));
        }
        if tls && p != SECURE_PROTOCOL {
            return Err(unenforceable(
                format!("zenoh.{which}"),
                format!("`{ep}` is plaintext but [zenoh.tls] is set: every link must be quic/"),
            ));
        }
        if !tls && p == SECURE_PROTOCOL {
            return Err(unenforceable(
                "zenoh.tls",
                format!("`{ep}` needs [zenoh.tls] (ca, cert, key)"),
            ));
        }
    }
    Ok(())
}

/// Checks that the PEM files exist and are readable.
pub fn check_files(tls: &TlsSettings) -> Result<(), Unenforceable> {
    for (name, path) in [("ca", &tls.ca), ("cert", &tls.cert), ("key", &tls.key)] {
        if let Err(e) = std::fs::read(path) {
            return Err(unenforceable(
                format!("zenoh.tls.{name}"),
                format!("cannot read `{}`: {e}", path.display()),
            ));
        }
    }
    Ok(())
}

fn path_json(p: &Path) -> String {
    serde_json::to_string(&p.display().to_string()).unwrap_or_else(|_| "null".to_owned())
}

/// The Zenoh configuration values of `tls` (keys under `transport/link/tls`).
pub fn tls_config(tls: &TlsSettings) -> Vec<(&'static str, String)> {
    vec![
        ("transport/link/tls/root_ca_certificate", path_json(&tls.ca)),
        (
            "transport/link/tls/listen_certificate",
            path_json(&tls.cert),
        ),
        ("transport/link/tls/listen_private_key", path_json(&tls.key)),
        (
            "transport/link/tls/connect_certificate",
            path_json(&tls.cert),
        ),
        (
            "transport/link/tls/connect_private_key",
            path_json(&tls.key),
        ),
        ("transport/link/tls/enable_mtls", "true".to_owned()),
        (
            "transport/link/tls/verify_name_on_connect",
            tls.verify_name.to_string(),
        ),
        // A certificate that expires closes its links (a revoked robot is cut off by expiry).
        (
            "transport/link/tls/close_link_on_expiration",
            "true".to_owned(),
        ),
    ]
}

/// Refuses a final configuration that asks for what this build does not implement.
pub fn check_unsupported(cfg: &zenoh::Config) -> Result<(), Unenforceable> {
    for (key, reason) in UNSUPPORTED {
        let set = cfg
            .get_json(key)
            .map(|v| v != "null" && v != "\"\"")
            .unwrap_or(false);
        if set {
            return Err(unenforceable(format!("zenoh config `{key}`"), reason));
        }
    }
    Ok(())
}

/// The endpoints at `key` (`listen/endpoints`) of a Zenoh configuration. Zenoh stores them
/// as a list, or per mode (`{ router: [...], peer: [...] }`).
pub fn endpoints(cfg: &zenoh::Config, key: &str) -> Vec<String> {
    let Ok(text) = cfg.get_json(key) else {
        return Vec::new();
    };
    let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    let mut push = |v: &serde_json::Value| {
        if let Some(a) = v.as_array() {
            out.extend(a.iter().filter_map(|e| e.as_str().map(str::to_owned)));
        }
    };
    match &v {
        serde_json::Value::Object(per_mode) => per_mode.values().for_each(&mut push),
        other => push(other),
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_must_match_the_tls_setting() {
        let tcp = vec!["tcp/127.0.0.1:7450".to_owned()];
        let quic = vec!["quic/127.0.0.1:7450".to_owned()];
        assert!(check_endpoints("listen", &tcp, false).is_ok());
        assert!(check_endpoints("listen", &quic, true).is_ok());
        let e = check_endpoints("connect", &tcp, true).expect_err("plaintext with tls");
        assert_eq!(e.field, "zenoh.connect");
        let e = check_endpoints("listen", &quic, false).expect_err("quic without settings");
        assert_eq!(e.field, "zenoh.tls");
        let e = check_endpoints("listen", &["udp/127.0.0.1:1".to_owned()], false).expect_err("udp");
        assert!(e.reason.contains("tcp/ and quic/"), "{e}");
    }

    #[test]
    fn the_unsound_tls_link_is_refused_with_or_without_certificates() {
        for tls in [false, true] {
            let e = check_endpoints("listen", &["tls/127.0.0.1:7450".to_owned()], tls)
                .expect_err("tls/");
            assert_eq!(e.field, "zenoh.listen");
            assert!(
                e.reason.contains("#2557") && e.reason.contains("quic/"),
                "{e}"
            );
        }
    }

    #[test]
    fn ignored_authentication_settings_are_refused() {
        let mut cfg = zenoh::Config::default();
        assert!(check_unsupported(&cfg).is_ok());
        cfg.insert_json5("transport/auth/usrpwd/user", "\"robot\"")
            .expect("key");
        let e = check_unsupported(&cfg).expect_err("usrpwd");
        assert!(e.field.contains("usrpwd/user"), "{e}");
    }
}
