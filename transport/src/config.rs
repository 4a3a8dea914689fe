//! The layered configuration machinery shared by every daemon: **defaults → TOML file →
//! environment (`<PREFIX><SECTION>__<FIELD>`) → command-line flags**, later layers win.
//!
//! A daemon's configuration is one `serde` struct tree whose structs all carry
//! `#[serde(deny_unknown_fields, default)]`; this module never needs to know its fields:
//!
//! * the defaults are the struct's `Default`, serialised to a TOML table;
//! * the file is parsed as TOML and checked on its own first, so that its errors carry the
//!   file's line and column; it is then deep-merged over the defaults (tables merge, arrays and
//!   scalars replace);
//! * each environment variable with the prefix names a dotted path: `HOMEWARD_GOSSIP__RATE_HZ=5`
//!   sets `gossip.rate_hz` (`__` separates levels, names are lower-cased). Values are TOML
//!   (`5`, `true`, `[1.0, 2.0]`, `["tcp/127.0.0.1:7450"]`); a value that is not valid TOML, or
//!   whose default is a string, is taken as a plain string. An unknown variable with the prefix
//!   is an error (unknown fields are rejected everywhere);
//! * flags arrive as [`Override`]s (a dotted path and a TOML value) built by the daemon's CLI;
//! * every override is checked on its own, so that an error names the variable or flag that
//!   caused it; finally [`Validate::validate`] checks ranges and cross-field rules, naming the
//!   field.

use std::path::{Path, PathBuf};

use homeward_common::check::ValueError;
use serde::de::DeserializeOwned;
use serde::Serialize;

/// Why a configuration was refused. Every variant names where the problem is.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// The configuration file could not be read.
    #[error("cannot read the config file `{path}`: {reason}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The OS error.
        reason: String,
    },
    /// The configuration file is not valid TOML, or has an unknown or mistyped field.
    #[error("config file `{path}`: {message}")]
    File {
        /// The file.
        path: PathBuf,
        /// The TOML/serde message, with line, column and field.
        message: String,
    },
    /// An environment variable or flag could not be applied.
    #[error("{source_name} (config field `{field}`): {message}")]
    Override {
        /// `env HOMEWARD_X__Y` or `flag --x`.
        source_name: String,
        /// The dotted field path, e.g. `gossip.rate_hz`.
        field: String,
        /// The serde message (unknown field, wrong type, ...).
        message: String,
    },
    /// The merged configuration does not deserialise (should be caught by the layers above).
    #[error("configuration: {0}")]
    Merged(String),
    /// A field has an impossible value.
    #[error("config field `{field}`: {reason}")]
    Invalid {
        /// The dotted field path.
        field: String,
        /// The rule broken, with the offending value.
        reason: String,
    },
    /// A number out of its range (the core's range checks, named by the dotted field path).
    #[error(transparent)]
    Range(#[from] ValueError),
}

impl ConfigError {
    /// The dotted path of the field refused, for a range or cross-field error.
    pub fn field(&self) -> Option<&str> {
        match self {
            Self::Invalid { field, .. } => Some(field),
            Self::Range(e) => Some(e.name),
            _ => None,
        }
    }

    /// An [`ConfigError::Invalid`] for `field`.
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::Invalid {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

/// Range and cross-field checks run after the layers are merged.
pub trait Validate {
    /// `Ok(())` if the configuration can run; the error names the field.
    fn validate(&self) -> Result<(), ConfigError>;
}

/// One value set from outside the file: a dotted path, a value, and where it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    /// Dotted path into the configuration, e.g. `zenoh.listen`.
    pub path: String,
    /// The value.
    pub value: toml::Value,
    /// Shown in errors: `flag --listen`, `env HOMEWARD_ROBOT`.
    pub source_name: String,
}

impl Override {
    /// An override from a command-line flag.
    pub fn flag(flag: &str, path: &str, value: impl Into<toml::Value>) -> Self {
        Self {
            path: path.to_owned(),
            value: value.into(),
            source_name: format!("flag {flag}"),
        }
    }

    /// Parses `path=value` (the generic `--set` flag); the value is TOML, or a plain string.
    pub fn parse_assignment(flag: &str, s: &str) -> Result<Self, ConfigError> {
        let Some((path, raw)) = s.split_once('=') else {
            return Err(ConfigError::Override {
                source_name: format!("flag {flag}"),
                field: s.to_owned(),
                message: "expected `path.to.field=value`".to_owned(),
            });
        };
        Ok(Self {
            path: path.trim().to_owned(),
            value: parse_value(raw.trim(), false),
            source_name: format!("flag {flag} {path}"),
        })
    }
}

/// Parses `raw` as a TOML value; falls back to a string (always a string if `as_string`).
fn parse_value(raw: &str, as_string: bool) -> toml::Value {
    if as_string {
        return toml::Value::String(raw.to_owned());
    }
    match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t
            .remove("v")
            .unwrap_or_else(|| toml::Value::String(raw.to_owned())),
        Err(_) => toml::Value::String(raw.to_owned()),
    }
}

/// Builds one daemon configuration from its layers. See the [module docs](self).
#[derive(Debug, Clone, Default)]
pub struct Loader {
    env_prefix: String,
    file: Option<PathBuf>,
    env: Vec<(String, String)>,
    overrides: Vec<Override>,
}

impl Loader {
    /// A loader reading environment variables that start with `env_prefix` (e.g. `HOMEWARD_`).
    pub fn new(env_prefix: impl Into<String>) -> Self {
        Self {
            env_prefix: env_prefix.into(),
            ..Self::default()
        }
    }

    /// The TOML file layer (none: defaults only).
    pub fn file(mut self, path: Option<&Path>) -> Self {
        self.file = path.map(Path::to_path_buf);
        self
    }

    /// The environment layer: pass `std::env::vars()`; variables without the prefix are ignored.
    pub fn env(mut self, vars: impl IntoIterator<Item = (String, String)>) -> Self {
        let prefix = self.env_prefix.clone();
        self.env = vars
            .into_iter()
            .filter(|(k, _)| k.starts_with(&prefix) && k.len() > prefix.len())
            .collect();
        self.env.sort();
        self
    }

    /// The flag layer, applied last in the given order.
    pub fn overrides(mut self, overrides: impl IntoIterator<Item = Override>) -> Self {
        self.overrides.extend(overrides);
        self
    }

    /// Merges the layers into `T` and validates it.
    pub fn load<T>(&self) -> Result<T, ConfigError>
    where
        T: Serialize + DeserializeOwned + Default + Validate,
    {
        let defaults = toml::Table::try_from(T::default())
            .map_err(|e| ConfigError::Merged(format!("defaults do not serialise: {e}")))?;
        let mut merged = toml::Value::Table(defaults.clone());

        if let Some(path) = &self.file {
            let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Read {
                path: path.clone(),
                reason: e.to_string(),
            })?;
            // Checked alone first: toml's messages then point into the user's file.
            toml::from_str::<T>(&text).map_err(|e| ConfigError::File {
                path: path.clone(),
                message: e.to_string().trim_end().to_owned(),
            })?;
            let table: toml::Table = toml::from_str(&text).map_err(|e| ConfigError::File {
                path: path.clone(),
                message: e.to_string(),
            })?;
            merge(&mut merged, toml::Value::Table(table));
        }

        let mut layers: Vec<Override> = Vec::with_capacity(self.env.len() + self.overrides.len());
        for (name, raw) in &self.env {
            let path = name[self.env_prefix.len()..]
                .to_ascii_lowercase()
                .replace("__", ".");
            let default_is_string =
                matches!(lookup(&defaults, &path), Some(toml::Value::String(_)));
            layers.push(Override {
                value: parse_value(raw, default_is_string),
                path,
                source_name: format!("env {name}"),
            });
        }
        layers.extend(self.overrides.iter().cloned());

        for o in &layers {
            let mut candidate = merged.clone();
            set_path(&mut candidate, &o.path, o.value.clone()).map_err(|message| {
                ConfigError::Override {
                    source_name: o.source_name.clone(),
                    field: o.path.clone(),
                    message,
                }
            })?;
            T::deserialize(candidate.clone()).map_err(|e| ConfigError::Override {
                source_name: o.source_name.clone(),
                field: o.path.clone(),
                message: e.to_string().trim_end().to_owned(),
            })?;
            merged = candidate;
        }

        let cfg = T::deserialize(merged).map_err(|e| ConfigError::Merged(e.to_string()))?;
        cfg.validate()?;
        Ok(cfg)
    }
}

/// Deep merge: tables merge key by key, anything else replaces. A table whose `type` tag
/// differs from the base's (an internally tagged enum switching variant, e.g. a mission
/// `kind`) replaces it whole: the old variant's fields are not the new one's.
fn merge(base: &mut toml::Value, top: toml::Value) {
    match (base, top) {
        (toml::Value::Table(b), toml::Value::Table(t))
            if b.get("type").is_none()
                || t.get("type").is_none()
                || b.get("type") == t.get("type") =>
        {
            for (k, v) in t {
                match b.get_mut(&k) {
                    Some(slot) => merge(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (slot, v) => *slot = v,
    }
}

fn lookup<'a>(table: &'a toml::Table, path: &str) -> Option<&'a toml::Value> {
    let mut parts = path.split('.');
    let mut cur = table.get(parts.next()?)?;
    for p in parts {
        cur = cur.as_table()?.get(p)?;
    }
    Some(cur)
}

fn set_path(root: &mut toml::Value, path: &str, value: toml::Value) -> Result<(), String> {
    let parts: Vec<&str> = path.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(format!("`{path}` is not a dotted field path"));
    }
    let mut cur = root;
    for (i, p) in parts.iter().enumerate() {
        let toml::Value::Table(t) = cur else {
            return Err(format!("`{}` is not a section", parts[..i].join(".")));
        };
        if i + 1 == parts.len() {
            t.insert((*p).to_owned(), value);
            return Ok(());
        }
        cur = t
            .entry((*p).to_owned())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields, default)]
    struct Inner {
        rate_hz: f64,
        name: String,
        list: Vec<String>,
    }
    impl Default for Inner {
        fn default() -> Self {
            Self {
                rate_hz: 10.0,
                name: "x".into(),
                list: vec!["a".into()],
            }
        }
    }
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields, default)]
    struct Cfg {
        robot: String,
        inner: Inner,
        maybe: Option<u32>,
    }
    impl Validate for Cfg {
        fn validate(&self) -> Result<(), ConfigError> {
            if self.inner.rate_hz <= 0.0 {
                return Err(ConfigError::invalid("inner.rate_hz", "must be > 0"));
            }
            Ok(())
        }
    }

    fn file(text: &str) -> tempfile_like::TempFile {
        tempfile_like::TempFile::new(text)
    }

    mod tempfile_like {
        use std::path::PathBuf;
        use std::sync::atomic::{AtomicU32, Ordering};
        static N: AtomicU32 = AtomicU32::new(0);
        pub struct TempFile(pub PathBuf);
        impl TempFile {
            pub fn new(text: &str) -> Self {
                let p = std::env::temp_dir().join(format!(
                    "homeward-transport-cfg-{}-{}.toml",
                    std::process::id(),
                    N.fetch_add(1, Ordering::Relaxed)
                ));
                std::fs::write(&p, text).expect("write temp file");
                Self(p)
            }
        }
        impl Drop for TempFile {
            fn drop(&mut self) {
                let _ = std::fs::remove_file(&self.0);
            }
        }
    }

    fn env(pairs: &[(&str, &str)]) -> Vec<(String, String)> {
        pairs
            .iter()
            .map(|(k, v)| ((*k).to_owned(), (*v).to_owned()))
            .collect()
    }

    #[test]
    fn defaults_alone() {
        let c: Cfg = Loader::new("HW_").load().expect("defaults");
        assert_eq!(c, Cfg::default());
    }

    #[test]
    fn precedence_file_then_env_then_flags() {
        let f = file("robot = \"from-file\"\n[inner]\nrate_hz = 2.0\nname = \"file\"\n");
        let c: Cfg = Loader::new("HW_")
            .file(Some(&f.0))
            .env(env(&[
                ("HW_INNER__RATE_HZ", "3"),
                ("HW_ROBOT", "from-env"),
                ("OTHER", "ignored"),
            ]))
            .overrides([Override::flag("--robot", "robot", "from-flag")])
            .load()
            .expect("layers");
        assert_eq!(c.robot, "from-flag");
        assert_eq!(c.inner.rate_hz, 3.0, "env beats file");
        assert_eq!(c.inner.name, "file", "file beats defaults");
        assert_eq!(c.inner.list, vec!["a".to_string()], "untouched default");
    }

    #[test]
    fn env_strings_stay_strings_and_arrays_parse() {
        let c: Cfg = Loader::new("HW_")
            .env(env(&[
                ("HW_ROBOT", "12"),
                ("HW_INNER__LIST", "[\"tcp/127.0.0.1:1\", \"b\"]"),
                ("HW_MAYBE", "7"),
            ]))
            .load()
            .expect("env");
        assert_eq!(c.robot, "12");
        assert_eq!(c.inner.list.len(), 2);
        assert_eq!(c.maybe, Some(7));
    }

    #[test]
    fn unknown_file_field_is_rejected_with_its_name() {
        let f = file("[inner]\nrate_hz = 2.0\nrat_hz = 3.0\n");
        let e = Loader::new("HW_")
            .file(Some(&f.0))
            .load::<Cfg>()
            .expect_err("typo");
        let s = e.to_string();
        assert!(s.contains("rat_hz"), "{s}");
        assert!(matches!(e, ConfigError::File { .. }));
    }

    #[test]
    fn unknown_env_var_is_rejected_naming_the_variable() {
        let e = Loader::new("HW_")
            .env(env(&[("HW_INNER__NOPE", "1")]))
            .load::<Cfg>()
            .expect_err("unknown");
        let s = e.to_string();
        assert!(
            s.contains("HW_INNER__NOPE") && s.contains("inner.nope"),
            "{s}"
        );
    }

    #[test]
    fn mistyped_flag_names_the_flag_and_field() {
        let e = Loader::new("HW_")
            .overrides([Override::flag("--rate", "inner.rate_hz", "fast")])
            .load::<Cfg>()
            .expect_err("type");
        let s = e.to_string();
        assert!(s.contains("--rate") && s.contains("inner.rate_hz"), "{s}");
    }

    #[test]
    fn validation_names_the_field() {
        let e = Loader::new("HW_")
            .overrides([Override::parse_assignment("--set", "inner.rate_hz=-1").expect("parse")])
            .load::<Cfg>()
            .expect_err("range");
        assert_eq!(
            e,
            ConfigError::invalid("inner.rate_hz", "must be > 0"),
            "{e}"
        );
    }

    #[test]
    fn missing_file_is_a_read_error() {
        let e = Loader::new("HW_")
            .file(Some(Path::new("/nonexistent/homeward.toml")))
            .load::<Cfg>()
            .expect_err("missing");
        assert!(matches!(e, ConfigError::Read { .. }));
    }
}
