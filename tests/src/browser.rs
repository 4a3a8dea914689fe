//! A real headless Chromium, driven through `tests/browser/driver.mjs` (playwright-core):
//! one JSON command per line to it, one JSON answer per line back. Needs Node.js, the npm
//! packages of `tests/browser/` (`npm ci` there) and Debian's `chromium` (`.ci/run` installs
//! all three). Killed on drop.

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Duration;

use serde_json::{json, Value};
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader, Lines};
use tokio::process::{Child, ChildStdin, ChildStdout, Command};

/// How long one command may take (a page load on a loaded 2-core machine).
const ANSWER_WAIT: Duration = Duration::from_secs(60);

/// The folder of the driver and its npm packages.
pub fn driver_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("browser")
}

/// A browser with one page.
pub struct Browser {
    child: Child,
    stdin: ChildStdin,
    lines: Lines<BufReader<ChildStdout>>,
}

impl Browser {
    /// Starts the driver; panics naming what is missing.
    pub async fn launch() -> Self {
        let dir = driver_dir();
        assert!(
            dir.join("node_modules/playwright-core").is_dir(),
            "the browser test needs `npm ci` in {} (and Debian's chromium); .ci/run does both",
            dir.display()
        );
        let mut child = Command::new("node")
            .arg(dir.join("driver.mjs"))
            .current_dir(&dir)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .kill_on_drop(true)
            .spawn()
            .expect("spawn node (the browser test needs Node.js)");
        let stdin = child.stdin.take().expect("driver stdin");
        let lines = BufReader::new(child.stdout.take().expect("driver stdout")).lines();
        Self {
            child,
            stdin,
            lines,
        }
    }

    /// Sends `{"op": op, ...args}` and returns the answer; panics on a driver error.
    pub async fn ask(&mut self, op: &str, args: Value) -> Value {
        let mut cmd = args;
        cmd["op"] = json!(op);
        let line = format!("{cmd}\n");
        self.stdin
            .write_all(line.as_bytes())
            .await
            .expect("write to the browser driver");
        let answer = tokio::time::timeout(ANSWER_WAIT, self.lines.next_line())
            .await
            .unwrap_or_else(|_| panic!("the browser did not answer `{op}` in {ANSWER_WAIT:?}"))
            .expect("read the browser driver")
            .unwrap_or_else(|| panic!("the browser driver exited during `{op}`"));
        let v: Value = serde_json::from_str(&answer).expect("driver answers JSON");
        assert_eq!(v["ok"], true, "browser `{op}` failed: {}", v["error"]);
        v
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = self.child.start_kill();
    }
}
