//! FW2 in the maze simulator: exploration with returns, ES-CBF against the threshold baseline.

use homeward_common::homing::RobotModel;
use homeward_common::power::PowerModel;
use homeward_sim::exploration::{run, ExplorationConfig, ExplorationError, Method};
use homeward_sim::maze::Maze;
use homeward_sim::maze_campaign::{run_maze_campaign, MazeCampaignConfig};

fn short(v_r: f64) -> ExplorationConfig {
    let mut cfg = ExplorationConfig {
        sorties: 1,
        ..ExplorationConfig::default()
    };
    cfg.homing.e_nom = 5000.0;
    cfg.homing.v_r = v_r;
    cfg
}

/// J: what a return may bring back, the margin kept back on purpose plus 2 % of the budget.
fn unused_at_most(cfg: &ExplorationConfig) -> f64 {
    cfg.homing.energy_margin + 0.02 * cfg.homing.e_nom
}

fn maze(name: &str) -> Maze {
    Maze::builtin()
        .into_iter()
        .find(|m| m.name == name)
        .expect("built-in maze")
}

#[test]
fn es_cbf_explores_and_comes_back_inside_its_budget() {
    let cfg = short(0.5);
    let r = run(&cfg, &maze("rooms"), Method::EsCbf, 7).expect("valid run");
    assert_eq!(r.eoa.len(), 1, "{r:?}");
    assert!(!r.violated, "{r:?}");
    let eoa = r.eoa[0];
    assert!(
        (0.0..=unused_at_most(&cfg)).contains(&eoa),
        "EOA {eoa} J of {}",
        cfg.homing.e_nom
    );
    assert!(r.area > 60.0, "explored only {} m²", r.area);
    assert!(r.admitted > 0, "the planner's paths were used");
    assert_eq!(r.timeouts, 0);
    assert!(r.min_h_e >= 0.0, "h_e dipped to {} J", r.min_h_e);
    // The heading reserve covers what the return's turns actually cost.
    assert_eq!(r.turning_reserved.len(), 1, "{r:?}");
    let (reserved, used) = (r.turning_reserved[0], r.turning_used[0]);
    assert!(
        used > 0.0 && used <= reserved,
        "turning used {used} J, reserved {reserved} J"
    );
}

#[test]
fn a_low_threshold_runs_dry_on_a_slow_return_where_es_cbf_does_not() {
    let cfg = short(0.1);
    let m = maze("corridors");
    let baseline = run(&cfg, &m, Method::Threshold { tau: 0.3 }, 2).expect("valid run");
    assert!(baseline.violated, "{baseline:?}");
    assert!(baseline.eoa[0] < 0.0);
    let es = run(&cfg, &m, Method::EsCbf, 2).expect("valid run");
    assert!(!es.violated, "{es:?}");
    assert!(
        es.eoa[0] >= 0.0 && es.eoa[0] <= unused_at_most(&cfg),
        "{es:?}"
    );
}

#[test]
fn campaigns_are_deterministic_and_summarise_per_method_and_speed() {
    let dir = std::env::temp_dir().join(format!("homeward-maze-campaign-{}", std::process::id()));
    let config = |threads, out| MazeCampaignConfig {
        mazes: vec![maze("cave")],
        seeds: vec![0, 1],
        return_speeds: vec![0.5],
        methods: vec![Method::EsCbf, Method::Threshold { tau: 0.5 }],
        exploration: {
            let mut cfg = short(0.5);
            // The 2 % claim has to clear the 60 J margin.
            cfg.homing.e_nom = 6000.0;
            cfg
        },
        threads,
        out,
    };
    let one = run_maze_campaign(&config(1, None), |_| {}).expect("campaign");
    let two = run_maze_campaign(&config(2, Some(dir.clone())), |_| {}).expect("campaign");
    assert_eq!(one.groups, two.groups, "results depend only on the inputs");
    assert_eq!(one.groups.len(), 2);
    let es = &one.groups[0];
    assert_eq!(es.method, "es_cbf");
    assert_eq!((es.runs, es.eoa.len(), es.area.len()), (2, 2, 2));
    assert_eq!(es.violations, 0);
    assert!(one.claims.es_cbf_no_violation && one.claims.es_cbf_eoa_within_2pct);
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("summary.json")).expect("summary.json written"),
    )
    .expect("valid JSON");
    for field in [
        "runs",
        "violations",
        "eoa",
        "eoa_median_abs_frac",
        "area",
        "v_r",
        "method",
    ] {
        assert!(
            !summary["groups"][1][field].is_null(),
            "summary lacks `{field}`"
        );
    }
    let lines = std::fs::read_to_string(dir.join("runs.jsonl")).expect("runs.jsonl written");
    assert_eq!(lines.lines().count(), 4);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The filter's settings come from the config as written (a reserve setting included), and a
/// filter that does not model the robot that runs is refused before the first step.
#[test]
fn the_filter_models_the_robot_that_runs() {
    let cave = maze("cave");
    let mut cfg = short(0.5);
    let RobotModel::Unicycle { reserve, .. } = &mut cfg.homing.robot else {
        panic!("the default model is a unicycle");
    };
    reserve.eps_omega = 0.1;
    let params = cfg.homing_params(cave.station);
    assert!(
        matches!(params.settings.robot, RobotModel::Unicycle { reserve, .. } if reserve.eps_omega == 0.1),
        "{:?}",
        params.settings.robot
    );
    assert_eq!(
        params.settings.tracking, 0.5,
        "the maze's tracking distance"
    );

    let mut moved = cfg.clone();
    moved.drive.handle = 0.2;
    let refused = run(&moved, &cave, Method::EsCbf, 0).expect_err("another handle");
    assert!(matches!(refused, ExplorationError::Robot(_)), "{refused}");
    assert!(refused.to_string().contains("drive.handle"), "{refused}");

    cfg.homing.robot = RobotModel::SingleIntegrator {
        power: PowerModel {
            m0: 20.0,
            m1: 0.0,
            m2: 50.0,
        },
    };
    let refused = run(&cfg, &cave, Method::EsCbf, 0).expect_err("a single integrator");
    assert!(matches!(refused, ExplorationError::Robot(_)), "{refused}");
}

/// A fixed-duration run ends at its duration, however many returns fit; the return under way
/// then is cut off, neither recorded nor counted as a violation.
#[test]
fn a_fixed_duration_run_ends_on_time_and_does_not_count_the_cut_return() {
    let rooms = maze("rooms");
    let mut cfg = short(0.5);
    cfg.sorties = u32::MAX;
    cfg.duration = Some(400.0);
    let r = run(&cfg, &rooms, Method::Threshold { tau: 0.6 }, 3).expect("runs");
    assert!(
        r.time >= 400.0 && r.time < 400.0 + cfg.dt + cfg.t_ch + 1e-9,
        "ended at {} s",
        r.time
    );
    assert!(!r.eoa.is_empty(), "some return fits in 400 s: {r:?}");
    assert!(!r.violated && r.timeouts == 0, "{r:?}");
    cfg.duration = Some(-1.0);
    assert!(run(&cfg, &rooms, Method::EsCbf, 3).is_err());
}

#[test]
fn on_the_differential_drive_es_cbf_comes_back_inside_what_its_battery_delivered() {
    use homeward_sim::drive::settings::DriveSettings;
    use homeward_sim::exploration::DRIVE_IDLE_CURRENT;
    let plant = DriveSettings {
        idle_current: DRIVE_IDLE_CURRENT,
        ..DriveSettings::APPENDIX_A
    };
    let mut cfg = short(0.5)
        .on_the_drive(plant)
        .expect("a drive with an idle load");
    cfg.homing.e_nom = 1500.0;
    let r = run(&cfg, &maze("rooms"), Method::EsCbf, 3).expect("valid run");
    assert_eq!((r.eoa.len(), r.timeouts), (1, 0), "{r:?}");
    assert!(!r.violated && r.min_h_e >= 0.0, "{r:?}");
    // The energy is what the motors and the idle load drew from the pack, not a model's.
    let eoa = r.eoa[0];
    assert!(
        (0.0..=unused_at_most(&cfg)).contains(&eoa),
        "EOA {eoa} J of {}",
        cfg.homing.e_nom
    );
    // The drive spends beyond its steady surface (accelerating, the weave after turns): the
    // measured power, not the reserve, is what keeps the return inside the budget.
    assert!(r.turning_used[0] > 0.0, "{r:?}");
    // A drive without an idle load has no steady surface for Lemma 12.
    assert!(short(0.5).on_the_drive(DriveSettings::APPENDIX_A).is_err());
}
