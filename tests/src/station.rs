//! Harness pieces for the station's multi-process tests: spawning `homeward-station run`
//! (killed on drop), a test-side Zenoh session, scripted fake agents that publish valid
//! postcard estimates and liveliness tokens, a feed collector, and condition waits with
//! deadlines (never fixed sleeps).

use std::future::Future;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use homeward_common::battery::ExponentialBattery;
use homeward_common::ids::{FleetId, RobotId, StationId};
use homeward_common::keys;
use homeward_common::wire::{self, Discharge, Estimate, Phase};
use homeward_transport::{ZenohMode, ZenohSettings};
use zenoh::handlers::{FifoChannel, FifoChannelHandler};
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::sample::Sample;
use zenoh::Session;

use homeward_station::eventlog::{decode_line, LogRecord};
use homeward_station::service::status::{CapacityRefusal, CapacityReply, StationStatus};
use serde::de::DeserializeOwned;
use std::marker::PhantomData;

use crate::{free_port, unique, Child, DEADLINE};
use homeward_common::battery::TABLE_5_1;

pub use crate::station_bin;

/// Polls the async condition `cond` every 20 ms until it returns `Some`, panicking with
/// `what` after [`DEADLINE`] (the async sibling of [`crate::wait_until`]).
pub async fn wait_for<T, F, Fut>(what: &str, mut cond: F) -> T
where
    F: FnMut() -> Fut,
    Fut: Future<Output = Option<T>>,
{
    let start = Instant::now();
    loop {
        if let Some(v) = cond().await {
            return v;
        }
        assert!(
            start.elapsed() < DEADLINE,
            "timed out after {DEADLINE:?} waiting for {what}"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// A scratch directory under the system temp dir, removed on drop unless the test panicked.
pub struct ScratchDir(PathBuf);

impl ScratchDir {
    pub fn new(prefix: &str) -> Self {
        let p = std::env::temp_dir().join(unique(prefix));
        std::fs::create_dir_all(&p).expect("create scratch dir");
        Self(p)
    }

    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for ScratchDir {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("--- scratch dir kept at {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// One station under test.
pub struct StationUnderTest {
    pub fleet: FleetId,
    pub station: StationId,
    pub port: u16,
    pub log_path: PathBuf,
    pub proc: Child,
}

/// How to start a station: fleet/station ids, centre at the origin, the given radius, `δ_t`
/// and `T_ch`, a 10 Hz status, and `extra` flags.
pub struct StationSpec<'a> {
    pub fleet: &'a str,
    pub station: &'a str,
    pub dir: &'a Path,
    pub radius: f64,
    pub delta_t: f64,
    pub t_ch: f64,
    pub extra: &'a [&'a str],
}

impl StationSpec<'_> {
    /// Starts the station on a fresh port (or `port`), its log in `dir`; `run` numbers the
    /// process in failure messages.
    pub fn spawn(&self, port: Option<u16>, run: u32) -> StationUnderTest {
        let port = port.unwrap_or_else(free_port);
        let log_path = self.dir.join(format!("{}.log", self.station));
        let mut args: Vec<String> = [
            "run",
            "--fleet",
            self.fleet,
            "--station",
            self.station,
            "--zenoh-cfg",
            "listen/exit_on_failure:false",
            "--status-rate",
            "10",
        ]
        .iter()
        .map(|s| (*s).to_owned())
        .collect();
        args.extend([
            "--listen".to_owned(),
            format!("tcp/127.0.0.1:{port}"),
            "--radius".to_owned(),
            self.radius.to_string(),
            "--delta-t".to_owned(),
            self.delta_t.to_string(),
            "--t-ch".to_owned(),
            self.t_ch.to_string(),
            "--log-path".to_owned(),
            log_path.display().to_string(),
        ]);
        args.extend(self.extra.iter().map(|s| (*s).to_owned()));
        let name = format!("{}-{run}", self.station);
        StationUnderTest {
            fleet: FleetId::new(self.fleet).expect("fleet id"),
            station: StationId::new(self.station).expect("station id"),
            port,
            log_path,
            proc: Child::spawn(&name, &station_bin(), &args, &[]),
        }
    }
}

/// A peer session connected to the station's port, multicast off.
pub async fn test_session(port: u16) -> Session {
    let settings = ZenohSettings {
        mode: ZenohMode::Peer,
        connect: vec![format!("tcp/127.0.0.1:{port}")],
        ..ZenohSettings::default()
    };
    tokio::time::timeout(DEADLINE, homeward_transport::session::open(&settings))
        .await
        .expect("session open in time")
        .expect("session opens")
}

impl StationUnderTest {
    /// Waits until the station's liveliness token is visible from `session`.
    pub async fn wait_alive(&mut self, session: &Session) {
        let key = keys::alive_station(&self.fleet, &self.station);
        let start = Instant::now();
        loop {
            if let Some(status) = self.proc.try_status() {
                panic!("the station exited early ({status}):\n{}", self.proc.log());
            }
            if let Ok(replies) = session
                .liveliness()
                .get(key.as_str())
                .timeout(Duration::from_millis(500))
                .await
            {
                if replies.recv_async().await.is_ok() {
                    return;
                }
            }
            assert!(
                start.elapsed() < DEADLINE,
                "timed out waiting for the station's liveliness token:\n{}",
                self.proc.log_tail(30)
            );
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    /// SIGTERM, then the exit code (within [`DEADLINE`]).
    pub fn terminate(&mut self) -> Option<i32> {
        self.proc.signal("TERM");
        self.proc.wait_timeout(DEADLINE).and_then(|s| s.code())
    }

    /// The records of the durable log, read from the file; lines whose checksum or form is
    /// wrong (a write torn by a kill) are left out.
    pub fn log_records(&self) -> Vec<LogRecord> {
        read_log(&self.log_path)
    }

    /// Queries the capacity with `params` (e.g. `robots=8;delta_t=120`): the reply or the
    /// refusal; panics if no reply arrives or it does not decode.
    pub async fn capacity(
        &self,
        session: &Session,
        params: &str,
    ) -> Result<CapacityReply, CapacityRefusal> {
        let key = keys::station_capacity(&self.fleet, &self.station);
        let selector = if params.is_empty() {
            key
        } else {
            format!("{key}?{params}")
        };
        let replies = session
            .get(selector.as_str())
            .timeout(Duration::from_secs(5))
            .await
            .expect("get");
        let reply = tokio::time::timeout(DEADLINE, replies.recv_async())
            .await
            .expect("a reply in time")
            .expect("a reply (is the station up?)");
        fn json<T: DeserializeOwned>(b: &zenoh::bytes::ZBytes) -> T {
            serde_json::from_slice(&b.to_bytes()).expect("a capacity reply or refusal")
        }
        match reply.result() {
            Ok(sample) => {
                assert_eq!(
                    sample.key_expr().as_str(),
                    keys::station_capacity(&self.fleet, &self.station),
                    "replies come on the concrete key"
                );
                Ok(json(sample.payload()))
            }
            Err(e) => Err(json(e.payload())),
        }
    }
}

/// A JSON feed collected through a FIFO subscriber, each message decoded as the station's own
/// payload type `T` ([`StationStatus`] or [`LogRecord`]): a message that does not decode fails
/// the test, naming the payload.
pub struct Feed<T> {
    sub: Subscriber<FifoChannelHandler<Sample>>,
    what: PhantomData<fn() -> T>,
}

/// The station's status feed.
pub type StatusFeed = Feed<StationStatus>;
/// The station's events feed (the durable log's records).
pub type EventFeed = Feed<LogRecord>;

impl StatusFeed {
    pub async fn status(session: &Session, st: &StationUnderTest) -> Self {
        Self::declare(session, keys::station_status(&st.fleet, &st.station)).await
    }
}

impl EventFeed {
    pub async fn events(session: &Session, st: &StationUnderTest) -> Self {
        Self::declare(session, keys::station_events(&st.fleet, &st.station)).await
    }
}

impl<T: DeserializeOwned> Feed<T> {
    pub async fn declare(session: &Session, key: String) -> Self {
        let sub = session
            .declare_subscriber(key)
            .with(FifoChannel::new(10_000))
            .await
            .expect("declare subscriber");
        Self {
            sub,
            what: PhantomData,
        }
    }

    fn decode(sample: &Sample) -> T {
        let bytes = sample.payload().to_bytes();
        serde_json::from_slice(&bytes).unwrap_or_else(|e| {
            panic!(
                "a feed message that is not a {}: {e}: {}",
                std::any::type_name::<T>(),
                String::from_utf8_lossy(&bytes)
            )
        })
    }

    /// The next message, within [`DEADLINE`].
    pub async fn next(&self) -> T {
        let s = tokio::time::timeout(DEADLINE, self.sub.recv_async())
            .await
            .expect("a feed message in time")
            .expect("feed open");
        Self::decode(&s)
    }

    /// Messages until `pred` holds for one (returned last), within [`DEADLINE`].
    pub async fn until(&self, what: &str, pred: impl Fn(&T) -> bool) -> Vec<T>
    where
        T: std::fmt::Debug,
    {
        let start = Instant::now();
        let mut seen = Vec::new();
        loop {
            let left = DEADLINE.saturating_sub(start.elapsed());
            let s = tokio::time::timeout(left, self.sub.recv_async())
                .await
                .unwrap_or_else(|_| panic!("timed out waiting for {what}; saw {seen:#?}"))
                .expect("feed open");
            let v = Self::decode(&s);
            let done = pred(&v);
            seen.push(v);
            if done {
                return seen;
            }
        }
    }

    /// The first message for which `pred` holds, waiting as [`Feed::until`] does.
    pub async fn first(&self, what: &str, pred: impl Fn(&T) -> bool) -> T
    where
        T: std::fmt::Debug,
    {
        let mut seen = self.until(what, pred).await;
        seen.pop().expect("until returns the message it waited for")
    }

    /// Everything queued now, without waiting.
    pub fn drain(&self) -> Vec<T> {
        let mut out = Vec::new();
        while let Ok(Some(s)) = self.sub.try_recv() {
            out.push(Self::decode(&s));
        }
        out
    }
}

/// Table 5.1's battery with discharge rate `k_e`.
pub fn discharge(k_e: f64) -> Discharge {
    Discharge { k_e, ..TABLE_5_1 }
}

/// A scripted robot: publishes valid estimates of its own choosing on its estimate key.
pub struct FakeAgent {
    pub robot: RobotId,
    publisher: Publisher<'static>,
    seq: u64,
    pub incarnation: u64,
    pub discharge: Discharge,
    token: Option<LivelinessToken>,
    /// s, the stamp of the first estimate: the battery runs down from 8.0 V since then.
    first_stamp: Option<f64>,
}

impl FakeAgent {
    /// Declares the publisher and waits until the station's subscriber matches it.
    pub async fn new(session: &Session, fleet: &FleetId, robot: &str, k_e: f64) -> Self {
        let robot = RobotId::new(robot).expect("robot id");
        let publisher = session
            .declare_publisher(keys::estimate(fleet, &robot))
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .await
            .expect("declare publisher");
        wait_for("the station to subscribe to estimates", || async {
            publisher
                .matching_status()
                .await
                .ok()
                .filter(|m| m.matching())
                .map(|_| ())
        })
        .await;
        Self {
            robot,
            publisher,
            seq: 0,
            incarnation: 1,
            discharge: discharge(k_e),
            token: None,
            first_stamp: None,
        }
    }

    /// Declares the robot's liveliness token.
    pub async fn go_alive(&mut self, session: &Session, fleet: &FleetId) {
        let t = session
            .liveliness()
            .declare_token(keys::alive_agent(fleet, &self.robot))
            .await
            .expect("declare token");
        self.token = Some(t);
    }

    /// Undeclares the liveliness token (as a crash would).
    pub async fn vanish(&mut self) {
        if let Some(t) = self.token.take() {
            t.undeclare().await.expect("undeclare token");
        }
    }

    /// Publishes an estimate measured at `stamp` (fleet s) at `position`, as an honest agent
    /// would: the voltage runs down its own model from 8.0 V since the first stamp, and `T_a`
    /// is the arrival time (5.20) of that voltage and `V_m = 7.3 V`.
    pub async fn at(&mut self, stamp: f64, position: [f64; 2]) {
        self.seq += 1;
        let d = self.discharge;
        let battery = ExponentialBattery::new(d.v0, d.k_b, d.k_e).expect("battery");
        let since = stamp - *self.first_stamp.get_or_insert(stamp);
        let voltage = battery.discharge(8.0, since.max(0.0));
        let e = Estimate {
            robot: self.robot.clone(),
            seq: self.seq,
            incarnation: self.incarnation,
            stamp,
            position,
            voltage,
            v_m: 7.3,
            t_a: battery.arrival_time(voltage, 7.3),
            phase: Phase::Mission,
            discharge: self.discharge.into(),
        };
        let bytes = wire::try_encode(&e).expect("valid estimate");
        self.publisher.put(bytes).await.expect("put");
    }

    /// Publishes raw bytes on this robot's estimate key.
    pub async fn raw(&self, bytes: Vec<u8>) {
        self.publisher.put(bytes).await.expect("put");
    }
}

/// s, a base for scripted stamps: an hour before now, so that every scripted time is in the
/// station's past (the station stamps liveliness departures with its own clock).
pub fn script_base() -> f64 {
    homeward_transport::clock::wall_unix_now() - 3600.0
}

/// The records of a station's durable log file, through the log's own line decoder: lines
/// whose checksum or form is wrong (a write torn by a kill) are left out.
pub fn read_log(path: &Path) -> Vec<LogRecord> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| decode_line(l).ok())
        .collect()
}
