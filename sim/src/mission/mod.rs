//! Missions of the thesis's section 5.7: the nominal velocity `u_nom` a robot's own
//! controller proposes before Homeward filters it.
//!
//! Every mission computes a raw command (waypoint (5.54), Voronoi coverage (5.47), random walk
//! with escape (5.50)–(5.52)) and passes it through a first QP (5.49)/(5.53) that keeps the robot
//! out of the station region (`h_cs`, 5.48) and, when enabled, away from the other robots
//! (`h_col`, 5.51). The QP reuses [`SafetyFilter`] with `z = [u_x, u_y, 0]`.
//!
//! The API is deliberately small: [`MissionConfig`] (serde, strict) → [`Mission::new`] →
//! [`Mission::nominal`] once per robot and control step, given a [`WorldView`].

use homeward_common::check::{positive, ValueError};
use homeward_common::filter::{
    FilterSettings, Objective, Resolution, Row, RowClass, SafetyFilter, SpeedLimit,
};
use homeward_common::Vec2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::f64::consts::{PI, TAU};

/// An axis-aligned rectangular arena bounded by walls.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Arena {
    /// m, lower-left corner. Default (−3, −3): the thesis's 6 m × 6 m arena centred on the station.
    pub min: [f64; 2],
    /// m, upper-right corner. Default (3, 3).
    pub max: [f64; 2],
}

impl Default for Arena {
    fn default() -> Self {
        Self {
            min: [-3.0, -3.0],
            max: [3.0, 3.0],
        }
    }
}

impl Arena {
    /// Whether `x` lies inside, at least `margin` m from every wall.
    pub fn contains(&self, x: Vec2, margin: f64) -> bool {
        x.x >= self.min[0] + margin
            && x.x <= self.max[0] - margin
            && x.y >= self.min[1] + margin
            && x.y <= self.max[1] - margin
    }

    /// Clamp `x` to at least `margin` m inside the walls.
    pub fn clamp(&self, x: Vec2, margin: f64) -> Vec2 {
        Vec2::new(
            x.x.clamp(self.min[0] + margin, self.max[0] - margin),
            x.y.clamp(self.min[1] + margin, self.max[1] - margin),
        )
    }

    pub fn width(&self) -> f64 {
        self.max[0] - self.min[0]
    }

    pub fn height(&self) -> f64 {
        self.max[1] - self.min[1]
    }
}

/// A cylindrical obstacle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Obstacle {
    /// m, centre.
    pub center: [f64; 2],
    /// m, radius (the thesis: 0.15).
    pub radius: f64,
}

impl Obstacle {
    pub fn center(&self) -> Vec2 {
        Vec2::new(self.center[0], self.center[1])
    }
}

/// What a mission may look at in one control step.
#[derive(Debug, Clone, Copy)]
pub struct WorldView<'a> {
    /// s, simulation time.
    pub time: f64,
    /// s, control period.
    pub dt: f64,
    /// m, every robot's position (index = robot index; the daemon passes just its own).
    pub positions: &'a [Vec2],
    /// rad, every robot's heading when the body has one (unicycle); `None` for a point.
    pub headings: &'a [Option<f64>],
    /// Whether each robot is inside the charging region (excluded from coverage cells).
    pub charging: &'a [bool],
    pub obstacles: &'a [Obstacle],
}

/// Station keep-out of the first QP (5.48)–(5.49).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StationAvoidance {
    /// m, `Δ_safe,cs` of (5.48); must be at least the charging radius δ. Default 0.45.
    pub delta_safe: f64,
    /// 1/s, `p_cs` of (5.49). Default 1.
    pub gain: f64,
}

impl Default for StationAvoidance {
    fn default() -> Self {
        Self {
            delta_safe: 0.45,
            gain: 1.0,
        }
    }
}

/// Inter-robot collision avoidance of the first QP (5.51), (5.53).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CollisionAvoidance {
    /// Whether the `h_col` rows are added. Default false (the built-in random walks: true).
    pub enabled: bool,
    /// m, `δ_col` of (5.51). Default 0.3.
    pub delta_col: f64,
    /// 1/s, `p_col` of (5.53). Default 1.
    pub gain: f64,
    /// m, only robots closer than this get a row (sensing range). Default 1.
    pub range: f64,
}

impl Default for CollisionAvoidance {
    fn default() -> Self {
        Self {
            enabled: false,
            delta_col: 0.3,
            gain: 1.0,
            range: 1.0,
        }
    }
}

/// Parameters of the random walk with escape (5.50)–(5.52).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RandomWalk {
    /// m/s, base wheel speed `v_b` of (5.50). Default 0.15.
    pub base_speed: f64,
    /// m/s per rad, `k_rot` of (5.50). Default 0.05.
    pub k_rot: f64,
    /// m, wheel base `b` of (5.52) (Khepera IV: 0.105). Default 0.105.
    pub wheel_base: f64,
    /// m, handle distance `l` of (5.52). Default 0.05.
    pub handle: f64,
    /// m, range below which a proximity sensor reports (walls, obstacles, robots). Default 0.4.
    pub sense_range: f64,
    /// Number of proximity sensors spread evenly around the body (Khepera IV: 8). Default 8.
    pub sensors: usize,
    /// s, mean time between random changes of the wandering direction. Default 10.
    pub turn_period: f64,
}

impl Default for RandomWalk {
    fn default() -> Self {
        Self {
            base_speed: 0.15,
            k_rot: 0.05,
            wheel_base: 0.105,
            handle: 0.05,
            sense_range: 0.4,
            sensors: 8,
            turn_period: 10.0,
        }
    }
}

/// Which mission the robots run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum MissionKind {
    /// Waypoint navigation `u = −k (x − x_t)` (5.54), cycling through `waypoints`.
    Waypoint {
        /// 1/s, `k_WN`. Default 0.5.
        #[serde(default = "default_waypoint_gain")]
        gain: f64,
        /// m, a waypoint counts as reached within this distance. Default 0.1.
        #[serde(default = "default_tolerance")]
        tolerance: f64,
        /// m, the waypoints, shared by every robot (each robot starts at a different one).
        /// Empty (default): each robot draws random waypoints in the arena.
        #[serde(default)]
        waypoints: Vec<[f64; 2]>,
    },
    /// Coverage by Voronoi-centroid chasing (5.45)–(5.47), uniform density, cells approximated
    /// on a grid.
    Coverage {
        /// 1/s, `k_cov` of (5.47). Default 0.5.
        #[serde(default = "default_coverage_gain")]
        gain: f64,
        /// m, grid cell size of the Voronoi approximation. Default 0.2.
        #[serde(default = "default_cell")]
        cell: f64,
    },
    /// Random walk with wall and obstacle escape (5.50)–(5.52).
    RandomWalk(#[serde(default)] RandomWalk),
}

fn default_waypoint_gain() -> f64 {
    0.5
}
fn default_tolerance() -> f64 {
    0.1
}
fn default_coverage_gain() -> f64 {
    0.5
}
fn default_cell() -> f64 {
    0.2
}

impl Default for MissionKind {
    fn default() -> Self {
        MissionKind::Coverage {
            gain: default_coverage_gain(),
            cell: default_cell(),
        }
    }
}

/// A mission and its first QP. Default: coverage, station keep-out, no collision rows.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionConfig {
    /// The mission. Default: coverage.
    #[serde(default)]
    pub kind: MissionKind,
    /// Keep-out of the station (5.48)–(5.49).
    #[serde(default)]
    pub station: StationAvoidance,
    /// Inter-robot avoidance (5.51), (5.53).
    #[serde(default)]
    pub collision: CollisionAvoidance,
}

/// Invalid mission configuration or input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MissionError {
    #[error(transparent)]
    Value(#[from] ValueError),
    #[error("`station.delta_safe` = {delta_safe} m must be at least the charging radius {radius} m (5.48)")]
    KeepOutInsideStation { delta_safe: f64, radius: f64 },
    #[error("`random_walk.sensors` must be at least 1")]
    NoSensors,
    #[error("robot index {robot} is out of range: the mission was built for {robots} robots")]
    UnknownRobot { robot: usize, robots: usize },
    #[error("the world view lists {got} robots, the mission needs at least {needed}")]
    ShortView { got: usize, needed: usize },
    #[error("waypoint ({x}, {y}) lies outside the arena")]
    WaypointOutside { x: f64, y: f64 },
}

impl MissionConfig {
    /// Check every parameter against the station's charging radius `radius` (m).
    pub fn validate(&self, radius: f64) -> Result<(), MissionError> {
        positive("station.gain", self.station.gain)?;
        positive("station.delta_safe", self.station.delta_safe)?;
        if self.station.delta_safe < radius {
            return Err(MissionError::KeepOutInsideStation {
                delta_safe: self.station.delta_safe,
                radius,
            });
        }
        if self.collision.enabled {
            positive("collision.delta_col", self.collision.delta_col)?;
            positive("collision.gain", self.collision.gain)?;
            positive("collision.range", self.collision.range)?;
        }
        match &self.kind {
            MissionKind::Waypoint {
                gain, tolerance, ..
            } => {
                positive("gain", *gain)?;
                positive("tolerance", *tolerance)?;
            }
            MissionKind::Coverage { gain, cell } => {
                positive("gain", *gain)?;
                positive("cell", *cell)?;
            }
            MissionKind::RandomWalk(w) => {
                positive("base_speed", w.base_speed)?;
                positive("k_rot", w.k_rot)?;
                positive("wheel_base", w.wheel_base)?;
                positive("handle", w.handle)?;
                positive("sense_range", w.sense_range)?;
                positive("turn_period", w.turn_period)?;
                if w.sensors == 0 {
                    return Err(MissionError::NoSensors);
                }
            }
        }
        Ok(())
    }
}

/// Counters of the first QP.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct MissionStats {
    /// Steps in which the first QP modified the raw command.
    pub modified: u64,
    /// Steps in which the collision rows had to be dropped (only `h_cs` kept).
    pub relaxed: u64,
    /// Steps in which even `h_cs` alone failed and the robot was told to stop.
    pub fallbacks: u64,
}

#[derive(Debug, Clone)]
struct RobotState {
    rng: ChaCha8Rng,
    /// rad, the mission's own heading estimate (random walk on a point robot).
    heading: f64,
    /// rad, wandering direction of the random walk.
    target_heading: f64,
    /// Index of the current waypoint.
    waypoint: usize,
    /// Per-robot random waypoints (when none are configured).
    own_waypoints: Vec<Vec2>,
}

/// The missions of a fleet (or of one robot), with their first-QP filter.
#[derive(Debug, Clone)]
pub struct Mission {
    config: MissionConfig,
    arena: Arena,
    station_center: Vec2,
    u_max: f64,
    robots: Vec<RobotState>,
    filter: SafetyFilter,
    rows: Vec<Row>,
    stats: MissionStats,
    /// Cached coverage centroids, recomputed once per time step.
    centroids: Vec<Vec2>,
    centroid_time: f64,
    /// The circles (centre, radius) a random walker's sensors may see this step.
    near: Vec<(Vec2, f64)>,
}

impl Mission {
    /// Missions for `robots` robots in `arena`, station centred at `station_center` with
    /// radius `station_radius` (m), speed limit `u_max` (m/s). `seed` drives every random
    /// choice (per-robot streams, so robot `k`'s choices do not depend on the fleet size).
    pub fn new(
        config: MissionConfig,
        robots: usize,
        arena: Arena,
        station_center: Vec2,
        station_radius: f64,
        u_max: f64,
        seed: u64,
    ) -> Result<Self, MissionError> {
        config.validate(station_radius)?;
        positive("u_max", u_max)?;
        if let MissionKind::Waypoint { waypoints, .. } = &config.kind {
            if let Some(w) = waypoints
                .iter()
                .find(|w| !arena.contains(Vec2::new(w[0], w[1]), 0.0))
            {
                return Err(MissionError::WaypointOutside { x: w[0], y: w[1] });
            }
        }
        let keep_out = config.station.delta_safe;
        let states = (0..robots)
            .map(|k| {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                rng.set_stream(1000 + k as u64);
                let heading = rng.gen_range(-PI..PI);
                let target_heading = rng.gen_range(-PI..PI);
                let own_waypoints = (0..8)
                    .map(|_| random_point(&mut rng, &arena, station_center, keep_out + 0.2, 0.2))
                    .collect();
                RobotState {
                    rng,
                    heading,
                    target_heading,
                    waypoint: k,
                    own_waypoints,
                }
            })
            .collect();
        Ok(Self {
            config,
            arena,
            station_center,
            u_max,
            robots: states,
            filter: SafetyFilter::new(FilterSettings::default()),
            rows: Vec::with_capacity(16),
            stats: MissionStats::default(),
            centroids: Vec::new(),
            centroid_time: f64::NAN,
            near: Vec::new(),
        })
    }

    pub fn config(&self) -> &MissionConfig {
        &self.config
    }

    pub fn stats(&self) -> MissionStats {
        self.stats
    }

    /// The nominal velocity (m/s) of robot `robot`: the raw mission command through the first
    /// QP (5.49)/(5.53).
    pub fn nominal(&mut self, robot: usize, world: &WorldView<'_>) -> Result<Vec2, MissionError> {
        if robot >= self.robots.len() {
            return Err(MissionError::UnknownRobot {
                robot,
                robots: self.robots.len(),
            });
        }
        if world.positions.len() <= robot || world.headings.len() <= robot {
            return Err(MissionError::ShortView {
                got: world.positions.len().min(world.headings.len()),
                needed: robot + 1,
            });
        }
        let raw = self.raw(robot, world);
        Ok(self.first_qp(robot, world, raw))
    }

    fn raw(&mut self, robot: usize, world: &WorldView<'_>) -> Vec2 {
        let x = world.positions[robot];
        match self.config.kind.clone() {
            MissionKind::Waypoint {
                gain,
                tolerance,
                waypoints,
            } => {
                let st = &mut self.robots[robot];
                let list: Vec<Vec2> = if waypoints.is_empty() {
                    st.own_waypoints.clone()
                } else {
                    waypoints.iter().map(|w| Vec2::new(w[0], w[1])).collect()
                };
                let mut target = list[st.waypoint % list.len()];
                if (x - target).norm() < tolerance {
                    st.waypoint = (st.waypoint + 1) % list.len();
                    target = list[st.waypoint];
                }
                -gain * (x - target) // (5.54)
            }
            MissionKind::Coverage { gain, cell } => {
                if self.centroid_time != world.time || self.centroids.len() != world.positions.len()
                {
                    self.centroids =
                        voronoi_centroids(&self.arena, cell, world.positions, world.charging);
                    self.centroid_time = world.time;
                }
                gain * (self.centroids[robot] - x) // (5.47)
            }
            MissionKind::RandomWalk(w) => self.random_walk(robot, world, &w),
        }
    }

    /// (5.50)–(5.52): escape from whatever the proximity sensors see, else wander.
    fn random_walk(&mut self, robot: usize, world: &WorldView<'_>, w: &RandomWalk) -> Vec2 {
        let x = world.positions[robot];
        let arena = self.arena;
        let st = &mut self.robots[robot];
        let theta = world.headings[robot].unwrap_or(st.heading);
        // Change the wandering direction at random (a Poisson process of rate 1/turn_period).
        if st.rng.gen::<f64>() < world.dt / w.turn_period {
            st.target_heading = st.rng.gen_range(-PI..PI);
        }
        // Proximity sensors: sum of vectors towards each triggered sensor, weighted by how far
        // inside the range the echo is (closer = heavier; the thesis weights by the reading).
        // Only an echo inside the range counts, and no ray meets a circle or a wall nearer than
        // its distance: what is farther than the range is left out of the casts, and with
        // nothing near, no sensor fires (the same readings as casting every ray at all).
        let reach = w.sense_range + 1e-9;
        let walls_near = x.x - arena.min[0] < reach
            || arena.max[0] - x.x < reach
            || x.y - arena.min[1] < reach
            || arena.max[1] - x.y < reach;
        self.near.clear();
        let circles = world
            .obstacles
            .iter()
            .map(|o| (o.center(), o.radius))
            .chain(world.positions.iter().enumerate().filter_map(|(j, p)| {
                let other = j != robot && !world.charging.get(j).copied().unwrap_or(false);
                other.then_some((*p, 0.07))
            }));
        self.near
            .extend(circles.filter(|(c, r)| (x - c).norm() - r < reach));
        let mut resultant = Vec2::zeros();
        let mut triggered = false;
        for s in 0..w.sensors {
            if !walls_near && self.near.is_empty() {
                break;
            }
            let local = TAU * s as f64 / w.sensors as f64;
            let dir = Vec2::new((theta + local).cos(), (theta + local).sin());
            let mut reading = if walls_near {
                ray_to_walls(&arena, x, dir)
            } else {
                f64::INFINITY
            };
            for (c, r) in &self.near {
                reading = reading.min(ray_to_circle(x, dir, *c, *r));
            }
            if reading < w.sense_range {
                triggered = true;
                resultant += (w.sense_range - reading) * dir;
            }
        }
        let desired = if triggered && resultant.norm() > 1e-12 {
            let e = -resultant; // escape vector (Figure 5.7)
            e.y.atan2(e.x)
        } else {
            st.target_heading
        };
        let phi = wrap_angle(desired - theta);
        // (5.50): wheel speeds; v = (v_r + v_l)/2, ω = (v_r − v_l)/b.
        let v_right = w.base_speed + w.k_rot * phi;
        let v_left = w.base_speed - w.k_rot * phi;
        let v = 0.5 * (v_right + v_left);
        let omega = (v_right - v_left) / w.wheel_base;
        // (5.52): u_exp = R(θ) diag(1, l) [v, ω].
        let (s, c) = theta.sin_cos();
        let lw = w.handle * omega;
        let u = Vec2::new(c * v - s * lw, s * v + c * lw);
        if world.headings[robot].is_none() {
            st.heading = wrap_angle(theta + omega * world.dt);
        }
        u
    }

    /// (5.49)/(5.53): the closest velocity to `raw` keeping `h_cs ≥ 0` and, when enabled,
    /// `h_col ≥ 0` for every robot within range. Stage 0: all rows; stage 1: `h_cs` only;
    /// fallback: stop.
    fn first_qp(&mut self, robot: usize, world: &WorldView<'_>, raw: Vec2) -> Vec2 {
        let x = world.positions[robot];
        self.rows.clear();
        let st = self.config.station;
        let r = x - self.station_center;
        let d = r.norm();
        let n = if d > 1e-9 { r / d } else { Vec2::new(1.0, 0.0) };
        let h_cs = d - st.delta_safe; // (5.48)
        self.rows.push(Row {
            a: [n.x, n.y, 0.0],
            rhs: -st.gain * h_cs,
            class: RowClass::Energy,
            stages: 0b11,
        });
        let col = self.config.collision;
        if col.enabled {
            for (j, p) in world.positions.iter().enumerate() {
                if j == robot || world.charging.get(j).copied().unwrap_or(false) {
                    continue;
                }
                let rij = x - p;
                let dij = rij.norm();
                if dij > col.range || dij < 1e-9 {
                    continue;
                }
                let nij = rij / dij;
                self.rows.push(Row {
                    a: [nij.x, nij.y, 0.0],
                    rhs: -col.gain * (dij - col.delta_col), // (5.51), (5.53)
                    class: RowClass::Coordination,
                    stages: 0b01,
                });
            }
        }
        let objective = Objective {
            weights: [1.0, 1.0, 1.0],
            nominal: [raw.x, raw.y, 0.0],
            speed_limit: Some(SpeedLimit {
                max: self.u_max,
                axes: [0, 1],
            }),
        };
        // A raw command above the speed limit is scaled first so that "passed through" means
        // only that no row binds.
        let mut objective = objective;
        let speed = raw.norm();
        if speed > self.u_max {
            let k = self.u_max / speed;
            objective.nominal = [raw.x * k, raw.y * k, 0.0];
        }
        let out = self.filter.filter(&objective, &self.rows, 2, [0.0; 3]);
        match out.resolution {
            Resolution::PassedThrough => {}
            Resolution::Modified => self.stats.modified += 1,
            Resolution::Relaxed { .. } => self.stats.relaxed += 1,
            Resolution::Fallback { .. } => self.stats.fallbacks += 1,
        }
        Vec2::new(out.z[0], out.z[1])
    }
}

/// A uniformly random point in `arena`, `wall_margin` m from the walls and at least `keep_out`
/// m from the station centre.
pub fn random_point(
    rng: &mut ChaCha8Rng,
    arena: &Arena,
    station_center: Vec2,
    keep_out: f64,
    wall_margin: f64,
) -> Vec2 {
    loop {
        let p = Vec2::new(
            rng.gen_range(arena.min[0] + wall_margin..arena.max[0] - wall_margin),
            rng.gen_range(arena.min[1] + wall_margin..arena.max[1] - wall_margin),
        );
        if (p - station_center).norm() >= keep_out {
            return p;
        }
    }
}

/// Wrap an angle to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let mut a = a.rem_euclid(TAU);
    if a > PI {
        a -= TAU;
    }
    a
}

/// Distance along the unit ray `dir` from `x` (inside) to the first wall.
fn ray_to_walls(arena: &Arena, x: Vec2, dir: Vec2) -> f64 {
    let mut t = f64::INFINITY;
    if dir.x > 1e-12 {
        t = t.min((arena.max[0] - x.x) / dir.x);
    } else if dir.x < -1e-12 {
        t = t.min((arena.min[0] - x.x) / dir.x);
    }
    if dir.y > 1e-12 {
        t = t.min((arena.max[1] - x.y) / dir.y);
    } else if dir.y < -1e-12 {
        t = t.min((arena.min[1] - x.y) / dir.y);
    }
    t.max(0.0)
}

/// Distance along the unit ray `dir` from `x` to a circle, infinity when it misses.
fn ray_to_circle(x: Vec2, dir: Vec2, c: Vec2, r: f64) -> f64 {
    let m = x - c;
    let b = m.dot(&dir);
    let cc = m.norm_squared() - r * r;
    if cc <= 0.0 {
        return 0.0;
    }
    let disc = b * b - cc;
    if b > 0.0 || disc < 0.0 {
        return f64::INFINITY;
    }
    -b - disc.sqrt()
}

/// Centroids of the Voronoi cells (5.46) of `positions` in `arena` with uniform density,
/// approximated on a grid of `cell`-metre squares. Robots flagged in `excluded` (charging) get
/// no cell; their centroid is their own position. A robot whose cell holds no grid point keeps
/// its own position.
pub fn voronoi_centroids(
    arena: &Arena,
    cell: f64,
    positions: &[Vec2],
    excluded: &[bool],
) -> Vec<Vec2> {
    let n = positions.len();
    let mut sum = vec![Vec2::zeros(); n];
    let mut count = vec![0u32; n];
    let nx = (arena.width() / cell).ceil().max(1.0) as usize;
    let ny = (arena.height() / cell).ceil().max(1.0) as usize;
    let hx = arena.width() / nx as f64;
    let hy = arena.height() / ny as f64;
    let x_at = |ix: usize| arena.min[0] + (ix as f64 + 0.5) * hx;
    let active: Vec<usize> = (0..n)
        .filter(|k| !excluded.get(*k).copied().unwrap_or(false))
        .collect();
    if !active.is_empty() {
        let lines = CrossingLines::new(positions, &active);
        for iy in 0..ny {
            let qy = arena.min[1] + (iy as f64 + 0.5) * hy;
            let mut ix = 0;
            let mut owner = nearest(positions, &active, x_at(0), qy);
            while ix < nx {
                let qx = x_at(ix);
                let (cross, next) = lines.first_crossing(owner, qy);
                if cross < qx {
                    // A cell narrower than the grid: it holds no point of this row.
                    owner = next;
                    continue;
                }
                // The first grid point strictly beyond the crossing starts the next run (at
                // least the next point: `cross ≥ qx`; the cast saturates for no crossing).
                let beyond = (cross - arena.min[0]) / hx - 0.5;
                let end = ((beyond as usize).saturating_add(1)).clamp(ix + 1, nx);
                // Σ qx over the run: its length times the mean of its first and last points.
                let len = (end - ix) as f64;
                sum[owner] += Vec2::new(len * 0.5 * (qx + x_at(end - 1)), len * qy);
                count[owner] += (end - ix) as u32;
                ix = end;
                owner = next;
            }
        }
    }
    (0..n)
        .map(|k| {
            if count[k] == 0 {
                positions[k]
            } else {
                sum[k] / f64::from(count[k])
            }
        })
        .collect()
}

/// Along a row at `qy` the squared distance to robot k is qx² − 2 p_x,k qx + c_k with
/// c_k = p_x,k² + (qy − p_y,k)²: the qx² term is common, so the nearest robot is the lowest of
/// the lines c_k − 2 p_x,k qx, and it owns a run of grid points until a line with a larger p_x
/// crosses below its own. Each run's first point is decided by the distances themselves
/// (first minimum, as a scan of every robot would).
///
/// Where robot j's line crosses below robot o's is linear in the row:
/// qx = (c_j − c_o) / (2 (p_x,j − p_x,o)) = α + β qy, one pair table per call.
struct CrossingLines {
    /// Per owner, (α, β, j) of every robot j to its right, contiguous.
    lines: Vec<(f64, f64, usize)>,
    /// Per owner, its range in `lines`.
    span: Vec<(usize, usize)>,
}

impl CrossingLines {
    fn new(positions: &[Vec2], active: &[usize]) -> Self {
        let n = positions.len();
        let mut lines = Vec::with_capacity(n * n);
        let mut span = vec![(0usize, 0usize); n];
        for &o in active {
            let po = positions[o];
            let start = lines.len();
            for &j in active {
                let pj = positions[j];
                if pj.x > po.x {
                    let inv = 1.0 / (2.0 * (pj.x - po.x));
                    let alpha = (pj.x * pj.x - po.x * po.x + pj.y * pj.y - po.y * po.y) * inv;
                    lines.push((alpha, 2.0 * (po.y - pj.y) * inv, j));
                }
            }
            span[o] = (start, lines.len());
        }
        Self { lines, span }
    }

    /// Where along row `qy` another robot's line first crosses below `owner`'s, and which
    /// robot that is (the lower envelope); `(∞, owner)` when none does.
    fn first_crossing(&self, owner: usize, qy: f64) -> (f64, usize) {
        let (a, b) = self.span[owner];
        self.lines[a..b]
            .iter()
            .fold((f64::INFINITY, owner), |(m, k), &(alpha, beta, j)| {
                let x = alpha + beta * qy;
                if x < m {
                    (x, j)
                } else {
                    (m, k)
                }
            })
    }
}

/// The robot of `active` nearest to `(qx, qy)`; the first of equals.
fn nearest(positions: &[Vec2], active: &[usize], qx: f64, qy: f64) -> usize {
    let mut best = active[0];
    let mut best_d = f64::INFINITY;
    for &k in active {
        let p = positions[k];
        let d = (p.x - qx).powi(2) + (p.y - qy).powi(2);
        if d < best_d {
            best_d = d;
            best = k;
        }
    }
    best
}

#[cfg(test)]
mod tests;
