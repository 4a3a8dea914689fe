//! CSV export of log records (`homeward-station log --csv`).

use homeward_common::occupancy::OccupancyEvent;

use super::LogRecord;

/// The CSV header of [`csv_row`].
pub const CSV_HEADER: &str =
    "seq,station,wall,kind,t,robot,cycle,separation,error,first_cycle,time_inside,lost,waited,inside";

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_owned()
    }
}

/// One CSV row (no newline) for `record`; empty cells for fields its kind lacks. `inside` is
/// the robots already inside, separated by `;`.
pub fn csv_row(record: &LogRecord) -> String {
    let opt = |x: Option<f64>| x.map(|v| v.to_string()).unwrap_or_default();
    let e = &record.event;
    let (kind, t, robot) = (e.kind(), e.t(), e.robot());
    let (mut cycle, mut sep, mut err, mut first) = (String::new(), None, None, String::new());
    let (mut time_inside, mut lost, mut waited, mut inside) = (None, String::new(), None, "");
    let joined;
    match &record.event {
        OccupancyEvent::Arrival {
            cycle: c,
            separation,
            ..
        } => {
            cycle = c.to_string();
            if let Some(s) = separation {
                sep = Some(s.separation);
                err = Some(s.error);
                first = s.first_cycle.to_string();
            }
        }
        OccupancyEvent::Departure {
            time_inside: ti,
            lost: l,
            ..
        } => {
            time_inside = Some(*ti);
            lost = l.to_string();
        }
        OccupancyEvent::Overlap { inside: i, .. } => {
            joined = i.join(";");
            inside = &joined;
        }
        OccupancyEvent::Queueing {
            waited: w,
            inside: i,
            ..
        } => {
            waited = Some(*w);
            joined = i.join(";");
            inside = &joined;
        }
    }
    [
        record.seq.to_string(),
        csv_field(&record.station),
        record.wall.to_string(),
        kind.to_owned(),
        t.to_string(),
        csv_field(robot),
        cycle,
        opt(sep),
        opt(err),
        first,
        opt(time_inside),
        lost,
        opt(waited),
        csv_field(inside),
    ]
    .join(",")
}
