//! A fleet CA and node certificates for the security tests, made by the deployment's own
//! script (`deploy/pki/make-certs.sh`, openssl), so the tests prove the documented way works.

use std::path::{Path, PathBuf};
use std::process::Command;

use homeward_transport::TlsSettings;

/// A directory with `ca.pem` and `<name>.pem` / `<name>.key` per node.
#[derive(Debug, Clone)]
pub struct Pki {
    pub dir: PathBuf,
}

impl Pki {
    /// Creates the CA in `dir` (if missing) and a certificate for each of `names`.
    pub fn new(dir: &Path, names: &[&str]) -> Self {
        let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../deploy/pki/make-certs.sh");
        let out = Command::new("bash")
            .arg(&script)
            .arg(dir)
            .args(names)
            .output()
            .expect("run make-certs.sh (needs openssl)");
        assert!(
            out.status.success(),
            "make-certs.sh failed: {}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        Self {
            dir: dir.to_owned(),
        }
    }

    /// The TLS settings of node `cn`.
    pub fn tls(&self, cn: &str) -> TlsSettings {
        TlsSettings {
            ca: self.dir.join("ca.pem"),
            cert: self.dir.join(format!("{cn}.pem")),
            key: self.dir.join(format!("{cn}.key")),
            verify_name: true,
        }
    }

    /// `--set` assignments giving a daemon the certificate of `cn` (one inline table: the
    /// three files come together).
    pub fn sets(&self, cn: &str) -> Vec<String> {
        let t = self.tls(cn);
        vec![format!(
            "zenoh.tls={{ ca = \"{}\", cert = \"{}\", key = \"{}\" }}",
            t.ca.display(),
            t.cert.display(),
            t.key.display()
        )]
    }
}
