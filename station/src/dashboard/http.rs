//! The dashboard's HTTP side: the page (embedded: no CDN, works on an offline robot LAN), a
//! snapshot, the live event stream (server-sent events) and capacity what-ifs, which are
//! passed to the station's own capacity queryable. Read-only: every route is a GET.
//!
//! With a token configured every request must carry it (`?token=` or `Authorization: Bearer`);
//! a refused request is counted and answered 401.

use std::convert::Infallible;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

use axum::extract::{Query, Request, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::middleware::{self, Next};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use futures_util::stream::{self, Stream};
use homeward_transport::clock::wall_unix_now;
use homeward_transport::Shutdown;
use serde::Deserialize;
use tokio::sync::{broadcast, Semaphore};
use zenoh::Session;

use super::feed::{FrameMessage, Shared, SnapshotMessage, StreamMessage};
use crate::service::selector;

const INDEX_HTML: &str = include_str!("page/index.html");
const APP_JS: &str = include_str!("page/app.js");
const APP_CSS: &str = include_str!("page/app.css");
const FAVICON: &str = include_str!("page/favicon.svg");

/// How long a what-if waits for the capacity queryable.
const WHAT_IF_TIMEOUT: Duration = Duration::from_secs(3);

/// What the handlers need.
#[derive(Clone)]
pub struct App {
    pub shared: Arc<Shared>,
    pub session: Session,
    /// The station's capacity key.
    pub capacity_key: String,
    pub token: Option<Arc<str>>,
    pub streams: Arc<Semaphore>,
    /// Ends the open streams, so the server's graceful shutdown completes.
    pub shutdown: Shutdown,
}

/// Serves the dashboard on `listener` until `shutdown` fires.
pub async fn serve(
    listener: tokio::net::TcpListener,
    app: App,
    mut shutdown: Shutdown,
) -> std::io::Result<()> {
    let router = Router::new()
        .route("/", get(index))
        .route(
            "/app.js",
            get(|| async { asset("text/javascript", APP_JS) }),
        )
        .route("/app.css", get(|| async { asset("text/css", APP_CSS) }))
        .route(
            "/favicon.svg",
            get(|| async { asset("image/svg+xml", FAVICON) }),
        )
        .route("/api/snapshot", get(snapshot))
        .route("/api/status", get(statuses))
        .route("/api/stream", get(stream_events))
        .route("/api/capacity", get(what_if))
        .layer(middleware::from_fn_with_state(app.clone(), guard))
        .with_state(app);
    axum::serve(listener, router)
        .with_graceful_shutdown(async move { shutdown.recv().await })
        .await
}

/// The token check and the headers every answer carries.
async fn guard(State(app): State<App>, req: Request, next: Next) -> Response {
    if let Some(token) = &app.token {
        if !carries_token(&req, token) {
            app.shared
                .counters
                .unauthorised
                .fetch_add(1, Ordering::Relaxed);
            return (
                StatusCode::UNAUTHORIZED,
                "a valid dashboard token is required\n",
            )
                .into_response();
        }
    }
    let mut res = next.run(req).await;
    let h = res.headers_mut();
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static("default-src 'self'; frame-ancestors 'none'"),
    );
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    res
}

fn carries_token(req: &Request, token: &str) -> bool {
    let bearer = req
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "));
    // Percent-decoded: the page passes its token through `encodeURIComponent`.
    let query = Query::<TokenQuery>::try_from_uri(req.uri())
        .ok()
        .and_then(|q| q.0.token);
    let matches = |given: &str| same(given.as_bytes(), token.as_bytes());
    bearer.is_some_and(matches) || query.as_deref().is_some_and(matches)
}

/// The `token` of a request's query (other parameters are the route's).
#[derive(Debug, Deserialize)]
struct TokenQuery {
    token: Option<String>,
}

/// Compares without stopping at the first difference (the time does not tell the prefix).
fn same(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

fn asset(kind: &'static str, body: &'static str) -> Response {
    ([(header::CONTENT_TYPE, kind)], body).into_response()
}

async fn index() -> Response {
    asset("text/html; charset=utf-8", INDEX_HTML)
}

fn json(body: String) -> Response {
    json_with(StatusCode::OK, body)
}

fn json_with(status: StatusCode, body: String) -> Response {
    (status, [(header::CONTENT_TYPE, "application/json")], body).into_response()
}

async fn snapshot(State(app): State<App>) -> Response {
    let snap = app.shared.board().snapshot(wall_unix_now());
    let recording = app.shared.recording.lock().ok().and_then(|r| r.clone());
    let body = SnapshotMessage {
        frame: FrameMessage {
            frame: snap.frame,
            dashboard: app.shared.counters.view(),
            recording,
        },
        history: snap.history,
        intervals: snap.intervals,
    };
    match serde_json::to_string(&body) {
        Ok(body) => json(body),
        Err(e) => {
            tracing::error!("dashboard snapshot does not serialise: {e}");
            StatusCode::INTERNAL_SERVER_ERROR.into_response()
        }
    }
}

async fn statuses(State(app): State<App>) -> Response {
    let body = app.shared.board().statuses().to_string();
    json(body)
}

/// The live stream: `frame` once per station status, `event` per durable event.
async fn stream_events(State(app): State<App>) -> Response {
    let Ok(permit) = app.streams.clone().try_acquire_owned() else {
        app.shared
            .counters
            .streams_refused
            .fetch_add(1, Ordering::Relaxed);
        return (
            StatusCode::SERVICE_UNAVAILABLE,
            "too many dashboard streams open\n",
        )
            .into_response();
    };
    let counters = &app.shared.counters;
    counters.streams_open.fetch_add(1, Ordering::Relaxed);
    let rx = app.shared.stream.subscribe();
    let open = OpenStream {
        rx,
        shared: app.shared.clone(),
        shutdown: app.shutdown.clone(),
        _permit: permit,
    };
    Sse::new(events(open))
        .keep_alive(KeepAlive::new().interval(Duration::from_secs(15)))
        .into_response()
}

/// One open stream; dropping it (the page went away) frees its place.
struct OpenStream {
    rx: broadcast::Receiver<StreamMessage>,
    shared: Arc<Shared>,
    shutdown: Shutdown,
    _permit: tokio::sync::OwnedSemaphorePermit,
}

impl Drop for OpenStream {
    fn drop(&mut self) {
        self.shared
            .counters
            .streams_open
            .fetch_sub(1, Ordering::Relaxed);
    }
}

fn events(open: OpenStream) -> impl Stream<Item = Result<Event, Infallible>> {
    stream::unfold(open, |mut s| async move {
        loop {
            let next = tokio::select! {
                m = s.rx.recv() => m,
                _ = s.shutdown.recv() => return None,
            };
            match next {
                Ok(m) => {
                    s.shared
                        .counters
                        .stream_bytes
                        .fetch_add(m.data.len() as u64, Ordering::Relaxed);
                    let ev = Event::default().event(m.event).data(&*m.data);
                    return Some((Ok(ev), s));
                }
                Err(broadcast::error::RecvError::Lagged(n)) => {
                    s.shared
                        .counters
                        .stream_skipped
                        .fetch_add(n, Ordering::Relaxed);
                }
                Err(broadcast::error::RecvError::Closed) => return None,
            }
        }
    })
}

/// `GET /api/capacity?robots=&delta_t=&t_ch=`: empty fields are the station's current values.
#[derive(Debug, Deserialize)]
struct WhatIfForm {
    robots: Option<String>,
    delta_t: Option<String>,
    t_ch: Option<String>,
}

impl WhatIfForm {
    /// The queryable's selector parameters, each value parsed first (nothing of the caller's
    /// text reaches the selector but numbers), then checked by the queryable's own parser.
    fn parameters(&self) -> Result<String, String> {
        let mut parts = Vec::new();
        let fields = [
            ("robots", &self.robots),
            ("delta_t", &self.delta_t),
            ("t_ch", &self.t_ch),
        ];
        for (name, value) in fields {
            let Some(v) = value.as_deref().map(str::trim).filter(|v| !v.is_empty()) else {
                continue;
            };
            let n: f64 = v
                .parse()
                .ok()
                .filter(|n: &f64| n.is_finite())
                .ok_or_else(|| format!("{name}: `{v}` is not a number"))?;
            if name == "robots" {
                if n.fract() != 0.0 || !(1.0..=1e6).contains(&n) {
                    return Err(format!("robots: `{v}` is not a whole number of robots"));
                }
                parts.push(format!("robots={}", n as u64));
            } else if (name == "delta_t" && n <= 0.0) || n < 0.0 {
                return Err(format!(
                    "{name}: `{v}` must be {}",
                    if name == "delta_t" { "> 0 s" } else { ">= 0 s" }
                ));
            } else {
                parts.push(format!("{name}={n:?}"));
            }
        }
        let params = parts.join(";");
        selector::parse(&params).map_err(|e| e.to_string())?;
        Ok(params)
    }
}

async fn what_if(State(app): State<App>, Query(form): Query<WhatIfForm>) -> Response {
    let counters = &app.shared.counters;
    counters.what_ifs.fetch_add(1, Ordering::Relaxed);
    let refuse = |status: StatusCode, message: String| {
        counters.what_if_errors.fetch_add(1, Ordering::Relaxed);
        json_with(status, serde_json::json!({ "error": message }).to_string())
    };
    let params = match form.parameters() {
        Ok(p) => p,
        Err(e) => return refuse(StatusCode::BAD_REQUEST, e),
    };
    let selector = format!("{}?{params}", app.capacity_key);
    let replies = match app
        .session
        .get(selector.as_str())
        .timeout(WHAT_IF_TIMEOUT)
        .await
    {
        Ok(r) => r,
        Err(e) => return refuse(StatusCode::BAD_GATEWAY, format!("query failed: {e}")),
    };
    match tokio::time::timeout(WHAT_IF_TIMEOUT, replies.recv_async()).await {
        Ok(Ok(reply)) => match reply.result() {
            Ok(sample) => json(String::from_utf8_lossy(&sample.payload().to_bytes()).into_owned()),
            Err(e) => {
                let text = String::from_utf8_lossy(&e.payload().to_bytes()).into_owned();
                counters.what_if_errors.fetch_add(1, Ordering::Relaxed);
                json_with(StatusCode::BAD_REQUEST, text)
            }
        },
        _ => refuse(
            StatusCode::GATEWAY_TIMEOUT,
            "the capacity queryable did not answer".into(),
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn form(robots: &str, delta_t: &str, t_ch: &str) -> WhatIfForm {
        let some = |s: &str| Some(s.to_owned());
        WhatIfForm {
            robots: some(robots),
            delta_t: some(delta_t),
            t_ch: some(t_ch),
        }
    }

    #[test]
    fn what_if_fields_become_numbers_only() {
        assert_eq!(
            form("8", "120", "").parameters().as_deref(),
            Ok("robots=8;delta_t=120.0")
        );
        assert_eq!(form("", "", "").parameters().as_deref(), Ok(""));
        assert!(form("8;v0=3", "", "").parameters().is_err());
        assert!(form("2.5", "", "").parameters().is_err());
        assert!(form("0", "", "").parameters().is_err());
        assert!(form("", "-1", "").parameters().is_err());
        assert!(form("", "", "-1").parameters().is_err());
        assert_eq!(form("", "", "0").parameters().as_deref(), Ok("t_ch=0.0"));
        assert!(form("", "NaN", "").parameters().is_err());
    }

    fn request(uri: &str, bearer: Option<&str>) -> Request {
        let mut r = Request::builder().uri(uri);
        if let Some(b) = bearer {
            r = r.header(header::AUTHORIZATION, format!("Bearer {b}"));
        }
        r.body(axum::body::Body::empty()).expect("request")
    }

    #[test]
    fn a_token_is_read_percent_decoded_from_the_query_or_as_a_bearer() {
        // A base64 token, as `openssl rand -base64` makes, has `+`, `/` and `=`.
        let token = "ab+cd/ef=gh+ij/kl==";
        let encoded = "ab%2Bcd%2Fef%3Dgh%2Bij%2Fkl%3D%3D";
        assert!(carries_token(
            &request(&format!("/?token={encoded}"), None),
            token
        ));
        assert!(carries_token(
            &request(&format!("/api/capacity?robots=3&token={encoded}"), None),
            token
        ));
        assert!(carries_token(&request("/", Some(token)), token));
        assert!(!carries_token(&request("/", None), token));
        assert!(
            !carries_token(&request(&format!("/?token={token}"), None), token),
            "`+` is a space"
        );
        assert!(!carries_token(&request("/?token=ab", Some("ab")), token));
    }

    #[test]
    fn tokens_compare_whole() {
        assert!(same(b"abcdefgh", b"abcdefgh"));
        assert!(!same(b"abcdefgh", b"abcdefgi"));
        assert!(!same(b"abc", b"abcdefgh"));
    }
}
