//! Validated identifiers for robots, charging stations and fleets.
//!
//! Every id becomes one chunk of a Zenoh key expression (see [`crate::keys`]), so it must never
//! contain `/` (a chunk separator), `*` or `$` (wildcards), `#` or `?` (reserved by Zenoh), or
//! start with `@` (verbatim chunks). Rather than enumerate what is forbidden, an id is limited to
//! a small alphabet that is safe everywhere (key expressions, file names, log lines, JSON):
//!
//! * 1 to [`MAX_ID_LEN`] (64) bytes;
//! * ASCII letters, digits, `-`, `_` and `.` only (so no whitespace, no `/ * $ # ? @`);
//! * the first character is a letter or a digit (so no leading `.`, `-` or `_`).
//!
//! Ids are case-sensitive: `R1` and `r1` are different robots.
//!
//! The types serialise as plain strings and validate when deserialised, so a malformed id in a
//! configuration file or a message is refused at the border with an [`IdError`] that names the
//! kind of id and the reason.

use std::borrow::Borrow;
use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize, Serializer};

/// The longest id accepted, in bytes.
pub const MAX_ID_LEN: usize = 64;

/// Which kind of id an [`IdError`] is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum IdKind {
    /// A [`RobotId`].
    Robot,
    /// A [`StationId`].
    Station,
    /// A [`FleetId`].
    Fleet,
}

impl fmt::Display for IdKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            IdKind::Robot => "robot",
            IdKind::Station => "station",
            IdKind::Fleet => "fleet",
        })
    }
}

/// Why an id was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum IdProblem {
    /// The id is the empty string.
    Empty,
    /// The id is longer than [`MAX_ID_LEN`] bytes.
    TooLong {
        /// Its length in bytes.
        len: usize,
    },
    /// The id contains a character outside `[A-Za-z0-9._-]`.
    ForbiddenChar(char),
    /// The id starts with `.`, `-` or `_`.
    BadFirstChar(char),
}

/// Formats a character for an error message: printable ASCII in backticks, anything else as
/// its code point (so whitespace and control characters are visible).
struct ShowChar(char);

impl fmt::Display for ShowChar {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.0.is_ascii_graphic() {
            write!(f, "`{}`", self.0)
        } else {
            write!(f, "U+{:04X}", u32::from(self.0))
        }
    }
}

impl fmt::Display for IdProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            IdProblem::Empty => f.write_str("is empty"),
            IdProblem::TooLong { len } => {
                write!(f, "is {len} bytes long (at most {MAX_ID_LEN})")
            }
            IdProblem::ForbiddenChar(c) => write!(f, "contains {}", ShowChar(*c)),
            IdProblem::BadFirstChar(c) => {
                write!(
                    f,
                    "starts with {} (must start with a letter or digit)",
                    ShowChar(*c)
                )
            }
        }
    }
}

/// An id was refused. The message names the kind of id, the id itself (escaped and shortened
/// if needed) and the rule it breaks, e.g.
/// ``robot id `a/b` contains `/`; ids must be one key chunk: letters, digits, '-', '_', '.'``.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub struct IdError {
    /// Which kind of id was being parsed.
    pub kind: IdKind,
    /// The refused input, verbatim.
    pub id: String,
    /// The rule it breaks.
    pub problem: IdProblem,
}

impl fmt::Display for IdError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // Show at most 80 characters of the input, escaped, so a hostile id cannot flood or
        // corrupt a log line.
        const SHOWN: usize = 80;
        let mut shown: String = self.id.chars().take(SHOWN).collect();
        if self.id.chars().count() > SHOWN {
            shown.push('…');
        }
        write!(
            f,
            "{} id `{}` {}; ids must be one key chunk: letters, digits, '-', '_', '.'",
            self.kind,
            shown.escape_debug(),
            self.problem
        )
    }
}

/// Checks `s` against the id rules (see the [module docs](self)).
pub fn check_id(kind: IdKind, s: &str) -> Result<(), IdError> {
    let fail = |problem| {
        Err(IdError {
            kind,
            id: s.to_owned(),
            problem,
        })
    };
    let Some(first) = s.chars().next() else {
        return fail(IdProblem::Empty);
    };
    if let Some(c) = s
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.')))
    {
        return fail(IdProblem::ForbiddenChar(c));
    }
    if !first.is_ascii_alphanumeric() {
        return fail(IdProblem::BadFirstChar(first));
    }
    if s.len() > MAX_ID_LEN {
        return fail(IdProblem::TooLong { len: s.len() });
    }
    Ok(())
}

macro_rules! define_id {
    ($(#[$doc:meta])* $name:ident, $kind:expr) => {
        $(#[$doc])*
        #[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Deserialize)]
        #[serde(try_from = "String")]
        pub struct $name(String);

        impl $name {
            /// The kind of id this type holds, as named in errors.
            pub const KIND: IdKind = $kind;

            /// Validates `id` (see the [module docs](crate::ids)).
            pub fn new(id: impl Into<String>) -> Result<Self, IdError> {
                let id = id.into();
                check_id(Self::KIND, &id)?;
                Ok(Self(id))
            }

            /// The id as a string slice; always a valid single key chunk.
            pub fn as_str(&self) -> &str {
                &self.0
            }

            /// The id as an owned string.
            pub fn into_string(self) -> String {
                self.0
            }
        }

        impl TryFrom<String> for $name {
            type Error = IdError;
            fn try_from(id: String) -> Result<Self, IdError> {
                Self::new(id)
            }
        }

        impl TryFrom<&str> for $name {
            type Error = IdError;
            fn try_from(id: &str) -> Result<Self, IdError> {
                Self::new(id)
            }
        }

        impl FromStr for $name {
            type Err = IdError;
            fn from_str(id: &str) -> Result<Self, IdError> {
                Self::new(id)
            }
        }

        impl From<$name> for String {
            fn from(id: $name) -> String {
                id.0
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(&self.0)
            }
        }

        impl AsRef<str> for $name {
            fn as_ref(&self) -> &str {
                &self.0
            }
        }

        /// Lets a `HashMap<Id, _>` or `BTreeMap<Id, _>` be looked up with a `&str`
        /// (ordering and hashing are those of the underlying string).
        impl Borrow<str> for $name {
            fn borrow(&self) -> &str {
                &self.0
            }
        }

        impl Serialize for $name {
            fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
                serializer.serialize_str(&self.0)
            }
        }
    };
}

define_id!(
    /// The id of one robot (and of its agent process), unique within a fleet.
    RobotId,
    IdKind::Robot
);
define_id!(
    /// The id of one charging station, unique within a fleet.
    StationId,
    IdKind::Station
);
define_id!(
    /// The id of a fleet: every key of one deployment lives under `homeward/@v1/<fleet>/`.
    FleetId,
    IdKind::Fleet
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_valid_ids() {
        for ok in [
            "r1",
            "R1",
            "0",
            "robot-07",
            "robot_07",
            "depot.north",
            "a.b-c_d",
            "9lives",
            "x.",
            "a..b",
            &"a".repeat(MAX_ID_LEN),
        ] {
            let id = RobotId::new(ok).expect("valid robot id");
            assert_eq!(id.as_str(), ok);
            assert_eq!(id.to_string(), ok);
            assert_eq!(
                ok.parse::<StationId>().expect("valid station id").as_str(),
                ok
            );
            assert_eq!(FleetId::try_from(ok).expect("valid fleet id").as_str(), ok);
        }
    }

    #[test]
    fn refuses_invalid_ids() {
        use IdProblem::*;
        let long = "a".repeat(MAX_ID_LEN + 1);
        let cases: Vec<(&str, IdProblem)> = vec![
            ("", Empty),
            (
                &long,
                TooLong {
                    len: MAX_ID_LEN + 1,
                },
            ),
            ("a/b", ForbiddenChar('/')),
            ("a*", ForbiddenChar('*')),
            ("**", ForbiddenChar('*')),
            ("$*", ForbiddenChar('$')),
            ("a#b", ForbiddenChar('#')),
            ("a?b", ForbiddenChar('?')),
            ("@v1", ForbiddenChar('@')),
            ("a@b", ForbiddenChar('@')),
            ("a b", ForbiddenChar(' ')),
            (" a", ForbiddenChar(' ')),
            ("a\n", ForbiddenChar('\n')),
            ("a\tb", ForbiddenChar('\t')),
            ("robot\u{e9}", ForbiddenChar('\u{e9}')),
            ("a:b", ForbiddenChar(':')),
            (".hidden", BadFirstChar('.')),
            ("-r", BadFirstChar('-')),
            ("_r", BadFirstChar('_')),
            ("..", BadFirstChar('.')),
        ];
        for (bad, problem) in cases {
            let err = RobotId::new(bad).expect_err("invalid robot id accepted");
            assert_eq!(err.kind, IdKind::Robot);
            assert_eq!(err.id, bad);
            assert_eq!(err.problem, problem, "for {bad:?}");
            assert!(bad.parse::<StationId>().is_err());
            assert!(FleetId::try_from(bad.to_owned()).is_err());
        }
    }

    #[test]
    fn error_messages_name_kind_and_reason() {
        let err = RobotId::new("a/b").expect_err("slash");
        assert_eq!(
            err.to_string(),
            "robot id `a/b` contains `/`; ids must be one key chunk: letters, digits, '-', '_', '.'"
        );
        let err = StationId::new("dock 1").expect_err("space");
        assert!(err
            .to_string()
            .starts_with("station id `dock 1` contains U+0020;"));
        let err = FleetId::new("").expect_err("empty");
        assert!(err.to_string().starts_with("fleet id `` is empty;"));
        let err = FleetId::new(".x").expect_err("dot");
        assert!(err.to_string().contains("starts with `.`"));
        let err = RobotId::new("a".repeat(100)).expect_err("long");
        assert!(err.to_string().contains("is 100 bytes long (at most 64)"));
        assert!(err.to_string().contains('…'));
        let err = RobotId::new("a\nINFO forged").expect_err("newline");
        assert!(!err.to_string().contains('\n'));
    }

    #[test]
    fn serde_is_a_plain_string_and_validates() {
        let id = RobotId::new("r1").expect("valid");
        assert_eq!(serde_json::to_string(&id).expect("serialise"), "\"r1\"");
        let back: RobotId = serde_json::from_str("\"r1\"").expect("deserialise");
        assert_eq!(back, id);
        let err = serde_json::from_str::<RobotId>("\"a/b\"").expect_err("invalid accepted");
        assert!(err.to_string().contains("robot id `a/b` contains `/`"));
        assert!(serde_json::from_str::<StationId>("\"\"").is_err());
        assert!(serde_json::from_str::<FleetId>("3").is_err());
    }

    #[test]
    fn ordering_hashing_and_borrow() {
        use std::collections::{BTreeSet, HashMap};
        let a = RobotId::new("a").expect("valid");
        let b = RobotId::new("b").expect("valid");
        assert!(a < b);
        let set: BTreeSet<_> = [b.clone(), a.clone()].into_iter().collect();
        assert_eq!(set.into_iter().collect::<Vec<_>>(), vec![a.clone(), b]);
        let mut map = HashMap::new();
        map.insert(a, 1);
        assert_eq!(map.get("a"), Some(&1));
    }
}
