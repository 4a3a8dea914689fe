//! A real headless Chromium, driven through `tests/browser/driver.mjs` (playwright-core):
//! one JSON command per line to it, one JSON answer per line back. Needs Node.js, the npm
//! packages of `tests/browser/` (`npm ci` there) and Debian's `chromium` (`.ci/run` installs
//! all three). Killed on drop.

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Duration;

use std::collections::BTreeMap;

use serde::de::DeserializeOwned;
use serde::Deserialize;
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

    /// Opens `url` and waits for the page's first live frame.
    pub async fn open(&mut self, url: &str) -> Frames {
        self.ask("open", json!({ "url": url })).await
    }

    /// Waits until the page has drawn `n` more frames.
    pub async fn wait_frames(&mut self, n: u64) -> Frames {
        self.ask("wait_frames", json!({ "n": n })).await
    }

    /// The fleet table as drawn.
    pub async fn rows(&mut self) -> PageRows {
        self.ask("rows", json!({})).await
    }

    /// The charger timeline and the voltage plot as drawn.
    pub async fn timeline(&mut self) -> Timeline {
        self.ask("timeline", json!({})).await
    }

    /// Fills the what-if form (an empty field for `None`), submits it and reads the answer.
    pub async fn what_if(
        &mut self,
        robots: Option<&str>,
        delta_t: Option<&str>,
        t_ch: Option<&str>,
    ) -> WhatIfShown {
        let args = json!({ "robots": robots, "delta_t": delta_t, "t_ch": t_ch });
        self.ask("whatif", args).await
    }

    /// Resizes the page and reads its layout.
    pub async fn viewport(&mut self, width: u32, height: u32) -> Layout {
        self.ask("viewport", json!({ "width": width, "height": height }))
            .await
    }

    /// A full-page PNG at `path`.
    pub async fn screenshot(&mut self, path: &Path) {
        let _: Value = self
            .ask("screenshot", json!({ "path": path.display().to_string() }))
            .await;
    }

    /// The page's own timing figures.
    pub async fn perf(&mut self) -> PagePerf {
        self.ask("perf", json!({})).await
    }

    /// Everything the page logged as an error so far.
    pub async fn errors(&mut self) -> Vec<ConsoleError> {
        let answer: ConsoleErrors = self.ask("errors", json!({})).await;
        answer.errors
    }

    /// Sends `{"op": op, ...args}` and decodes the answer; panics on a driver error or an
    /// answer of another shape.
    async fn ask<T: DeserializeOwned>(&mut self, op: &str, args: Value) -> T {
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
        let mut fields: serde_json::Map<String, Value> = serde_json::from_str(&answer)
            .unwrap_or_else(|e| {
                panic!("the driver's answer to `{op}` is not a JSON object ({e}): {answer}")
            });
        // `ok` and `error` are the driver's; the rest is the page's answer.
        let ok = fields.remove("ok");
        let error = fields.remove("error");
        assert_eq!(
            ok,
            Some(Value::Bool(true)),
            "browser `{op}` failed: {error:?}"
        );
        serde_json::from_value(Value::Object(fields))
            .unwrap_or_else(|e| panic!("the driver's answer to `{op}` ({e}): {answer}"))
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = self.child.start_kill();
    }
}

/// Frames the page has drawn.
#[derive(Debug, Clone, Deserialize)]
pub struct Frames {
    pub frames: u64,
}

/// The fleet table (`rows`).
#[derive(Debug, Clone, Deserialize)]
pub struct PageRows {
    pub frames: u64,
    /// fleet s, the stamp of the frame drawn (`None` before the first).
    pub now: Option<f64>,
    /// The link state the page shows.
    pub link: String,
    pub rows: Vec<PageRow>,
}

impl PageRows {
    /// The row of `robot`, if drawn.
    pub fn row(&self, robot: &str) -> Option<&PageRow> {
        self.rows.iter().find(|r| r.robot == robot)
    }
}

/// One robot's row: its cells by their `data-field`, each with its `data-value`.
#[derive(Debug, Clone, Deserialize)]
pub struct PageRow {
    pub robot: String,
    pub stale: bool,
    pub fields: BTreeMap<String, String>,
}

impl PageRow {
    /// The cell `field` as a number (`None`: empty or not a number).
    pub fn number(&self, field: &str) -> Option<f64> {
        self.fields.get(field).and_then(|v| v.parse().ok())
    }

    /// The cell `field` as text.
    pub fn text(&self, field: &str) -> Option<&str> {
        self.fields.get(field).map(String::as_str)
    }
}

/// The charger timeline and the voltage plot (`timeline`).
#[derive(Debug, Clone, Deserialize)]
pub struct Timeline {
    pub intervals: Vec<TimelineInterval>,
    pub predicted: Vec<TimelinePrediction>,
    /// The robots whose voltage is plotted.
    pub plotted: Vec<String>,
}

/// A stay in the charging region as drawn.
#[derive(Debug, Clone, Deserialize)]
pub struct TimelineInterval {
    pub robot: String,
    pub start: f64,
    /// `None` while the robot is inside.
    pub end: Option<f64>,
}

/// A predicted arrival as drawn.
#[derive(Debug, Clone, Deserialize)]
pub struct TimelinePrediction {
    pub robot: String,
    pub at: f64,
    pub conflict: bool,
}

/// The what-if form's answer: `answered` or `error`, and its fields by `data-field`.
#[derive(Debug, Clone, Deserialize)]
pub struct WhatIfShown {
    pub state: String,
    #[serde(flatten)]
    pub fields: BTreeMap<String, String>,
}

impl WhatIfShown {
    /// The field `name` as a number (`None`: absent, empty or not a number).
    pub fn number(&self, name: &str) -> Option<f64> {
        self.fields.get(name).and_then(|v| v.parse().ok())
    }
}

/// The page's layout at a viewport size.
#[derive(Debug, Clone, Deserialize)]
pub struct Layout {
    /// px the document is wider than the window (≤ 0: nothing to scroll sideways).
    pub overflow: f64,
    /// Columns of the main grid.
    pub columns: usize,
}

/// The page's own timing figures.
#[derive(Debug, Clone, Deserialize)]
pub struct PagePerf {
    /// ms per frame drawn.
    pub render_ms: Vec<f64>,
    pub frames: u64,
    /// ms from navigation to the first live frame drawn.
    pub first_frame_ms: Option<f64>,
    pub load_ms: Option<f64>,
    pub load_bytes: u64,
}

#[derive(Debug, Deserialize)]
struct ConsoleErrors {
    errors: Vec<ConsoleError>,
}

/// A console error or an uncaught exception of the page.
#[derive(Debug, Clone, Deserialize)]
pub struct ConsoleError {
    pub text: String,
    pub url: String,
}
