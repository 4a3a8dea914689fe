//! Key expressions at the edge. Homeward's keys are *built* by `homeward_common::keys` (one
//! function per key, typed ids); this module turns such a string into a Zenoh [`KeyExpr`],
//! refusing anything Zenoh would refuse, and — for keys one publishes or declares a token on —
//! anything with a wildcard.

use zenoh::key_expr::KeyExpr;

use crate::TransportError;

/// A key expression (wildcards allowed: for subscribers and queries).
pub fn pattern(key: impl Into<String>) -> Result<KeyExpr<'static>, TransportError> {
    let key = key.into();
    KeyExpr::try_from(key.clone()).map_err(|e| TransportError::InvalidKey {
        key,
        reason: e.to_string(),
    })
}

/// A concrete key (no `*`, `**` or `$*`: for publishers, puts and liveliness tokens).
pub fn concrete(key: impl Into<String>) -> Result<KeyExpr<'static>, TransportError> {
    let ke = pattern(key)?;
    if ke.is_wild() {
        return Err(TransportError::InvalidKey {
            key: ke.to_string(),
            reason: "a published key must not contain wildcards".to_owned(),
        });
    }
    Ok(ke)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_homeward_keys_and_refuses_bad_ones() {
        assert!(concrete("homeward/@v1/f/agent/r1/estimate").is_ok());
        assert!(pattern("homeward/@v1/f/agent/*/estimate").is_ok());
        assert!(concrete("homeward/@v1/f/agent/*/estimate").is_err());
        assert!(pattern("homeward//x").is_err());
        assert!(pattern("a/b/").is_err());
        assert!(pattern("a?b").is_err());
    }
}
