//! `sixbar simulate --ensemble`: the run for nine robots that cannot be told apart, and the
//! spread of its metrics.
//!
//! A 60 s result of this robot is decided by near-ties (which foot slips first, whether the
//! robot rocks back from an edge), so a 0.1 % change of a friction coefficient moves it by
//! several percent (`docs/plant.md`, "Convergence and sensitivity"). The ensemble
//! ([`perturbed_params`]: the given robot and eight within 0.2 % in friction or bar mass) gives
//! the number that is well conditioned, the mean, with its spread. Each member is the same
//! deterministic lockstep run as `sixbar simulate`; the members run on all cores.

use super::simulate::{Outcome, Setup, simulate};
use anyhow::{Context, anyhow};
use serde::Serialize;
use sixbar_model::Robot;
use sixbar_plant::ensemble::{Spread, perturbed_params};
use sixbar_plant::metrics::LocomotionMetrics;
use std::sync::atomic::{AtomicUsize, Ordering};

/// One member of the ensemble.
#[derive(Serialize)]
pub struct Member {
    /// How the robot differs from the given one (`as given`, `mu_s x 0.998`, ...).
    pub robot: &'static str,
    /// Its run.
    #[serde(flatten)]
    pub outcome: Outcome,
}

/// The spread of the headline metrics over the members (`None`: a member's value is not
/// finite, e.g. the stroke per distance of a robot that did not move).
#[derive(Serialize)]
pub struct Spreads {
    /// Net COM displacement (m).
    pub distance_m: Option<Spread>,
    /// Progress along the reference heading (m); `None` without `--heading`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub along_heading_m: Option<Spread>,
    /// Path length of the COM (m).
    pub path_length_m: Option<Spread>,
    /// Stroke per distance.
    pub stroke_per_distance: Option<Spread>,
    /// Tip-overs.
    pub tip_overs: Option<Spread>,
    /// Largest lateral drift from the straight path (m).
    pub lateral_drift_max_m: Option<Spread>,
    /// Direction of the mean net displacement (deg from +x).
    pub mean_direction_deg: f64,
    /// Length of the mean net displacement (m): below the mean distance when the members part
    /// in direction.
    pub mean_displacement_m: f64,
}

/// The ensemble's runs and spreads.
#[derive(Serialize)]
pub struct Ensemble {
    /// The members, the given robot first.
    pub members: Vec<Member>,
    /// Spreads of the metrics.
    pub spread: Spreads,
}

impl Ensemble {
    /// The members whose controller faulted, with the fault: a run that ends faulted is
    /// reported like any other, then as an error (as a single run).
    pub fn faults(&self) -> Vec<String> {
        self.members
            .iter()
            .filter_map(|m| {
                m.outcome
                    .fault
                    .as_ref()
                    .map(|f| format!("{}: {f}", m.robot))
            })
            .collect()
    }
}

/// Runs `setup`'s gait for the nine robots of [`perturbed_params`] of `setup.robot`, on up to
/// `threads` threads (each run is the one `sixbar simulate` makes, deterministic, so the result
/// does not depend on the thread count).
pub fn run_ensemble(setup: &Setup, threads: usize) -> anyhow::Result<Ensemble> {
    // every member is checked before any runs
    let robots = perturbed_params(setup.robot.params())
        .into_iter()
        .map(|(name, params)| {
            Robot::new(params)
                .map(|robot| (name, robot))
                .map_err(|e| anyhow!("ensemble member `{name}`: {e}"))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    // the members go to the threads as they free up; each thread returns what it ran
    let next = AtomicUsize::new(0);
    let mut outcomes: Vec<(usize, anyhow::Result<Outcome>)> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads.clamp(1, robots.len()))
            .map(|_| {
                scope.spawn(|| {
                    let mut ran = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some((name, robot)) = robots.get(i) else {
                            return ran;
                        };
                        let member = Setup {
                            robot: robot.clone(),
                            ..setup.clone()
                        };
                        // a member whose controller faulted ran to its end with the bars held, as
                        // a single run does; it is reported as such (its `fault`)
                        let outcome = simulate(&member, None, None)
                            .with_context(|| format!("ensemble member `{name}`"));
                        ran.push((i, outcome));
                    }
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|w| w.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
            .collect()
    });
    outcomes.sort_by_key(|(i, _)| *i);
    let mut members = Vec::with_capacity(robots.len());
    for ((name, _), (_, outcome)) in robots.iter().zip(outcomes) {
        members.push(Member {
            robot: name,
            outcome: outcome?,
        });
    }
    let metrics: Vec<_> = members.iter().map(|m| &m.outcome.metrics).collect();
    let spread = spreads(&metrics, setup.heading_rad.is_some());
    Ok(Ensemble { members, spread })
}

/// The spreads of the members' metrics `ms` (progress along the heading if `heading`).
fn spreads(ms: &[&LocomotionMetrics], heading: bool) -> Spreads {
    let of =
        |f: fn(&LocomotionMetrics) -> f64| Spread::of(&ms.iter().map(|m| f(m)).collect::<Vec<_>>());
    let n = ms.len() as f64;
    let (sx, sy) = ms.iter().fold((0.0, 0.0), |(x, y), m| {
        let d = m.net_displacement_m;
        (x + d[0], y + d[1])
    });
    let (mx, my) = (sx / n, sy / n);
    Spreads {
        distance_m: of(|m| m.distance_m),
        along_heading_m: of(|m| m.along_heading_m).filter(|_| heading),
        path_length_m: of(|m| m.path_length_m),
        stroke_per_distance: of(|m| m.stroke_per_distance),
        tip_overs: of(|m| f64::from(m.tip_overs)),
        lateral_drift_max_m: of(|m| m.lateral_drift_max_m),
        mean_direction_deg: my.atan2(mx).to_degrees(),
        mean_displacement_m: mx.hypot(my),
    }
}

/// Prints the ensemble as a table.
pub fn print(e: &Ensemble, setup: &Setup) {
    let first = &e.members[0].outcome;
    println!(
        "sixbar simulate --ensemble: {} ({}), {:.1} s of gait, physics step {} ms, string law {}",
        first.gait,
        setup.profile.name().to_uppercase(),
        first.metrics.duration_s,
        setup.plant.dt_s * 1e3,
        setup.plant.string_law,
    );
    println!(
        "  {} robots: the given one and {} within 0.2 % of it in friction or bar mass",
        e.members.len(),
        e.members.len() - 1
    );
    println!();
    // progress along the heading, for runs with one
    let heading = setup.heading_rad.is_some();
    let along = |v: String| {
        if heading {
            format!(" {v:>9}")
        } else {
            String::new()
        }
    };
    println!(
        "  {:<14} {:>10} {:>9}{} {:>8} {:>7} {:>5} {:>9}",
        "robot",
        "distance m",
        "dir deg",
        along("along m".into()),
        "path m",
        "SPD",
        "tips",
        "drift m"
    );
    for m in &e.members {
        let x = &m.outcome.metrics;
        println!(
            "  {:<14} {:>10.4} {:>9.1}{} {:>8.3} {:>7} {:>5} {:>9.4}",
            m.robot,
            x.distance_m,
            x.direction_deg,
            along(format!("{:.4}", x.along_heading_m)),
            x.path_length_m,
            if x.stroke_per_distance.is_finite() {
                format!("{:.2}", x.stroke_per_distance)
            } else {
                "-".into()
            },
            x.tip_overs,
            x.lateral_drift_max_m
        );
        if let Some(f) = &m.outcome.fault {
            println!("  {:<14} ^ {f}: the bars were held from there", "");
        }
    }
    let s = &e.spread;
    println!();
    let row = |name: &str, v: &Option<Spread>| match v {
        Some(v) => println!("  {name:<18} {v}"),
        None => println!("  {name:<18} not finite for every member (one did not move?)"),
    };
    row("distance (m):", &s.distance_m);
    if s.along_heading_m.is_some() {
        row("along heading (m):", &s.along_heading_m);
    }
    row("path length (m):", &s.path_length_m);
    row("SPD:", &s.stroke_per_distance);
    row("tip-overs:", &s.tip_overs);
    row("drift (m):", &s.lateral_drift_max_m);
    println!(
        "  mean displacement: {:.4} m towards {:.1} deg",
        s.mean_displacement_m, s.mean_direction_deg
    );
    println!();
    println!(
        "The members differ by less than any measurement could tell; the mean and its standard error"
    );
    println!(
        "are the result to quote, a single run is one draw (docs/plant.md, \"Convergence and sensitivity\")."
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cmd::simulate::Args;

    fn args(a: &[&str]) -> Result<Args, clap::Error> {
        #[derive(clap::Parser)]
        struct Cli {
            #[command(flatten)]
            a: Args,
        }
        <Cli as clap::Parser>::try_parse_from(std::iter::once("simulate").chain(a.iter().copied()))
            .map(|c| c.a)
    }

    #[test]
    fn the_ensemble_is_nine_simulate_runs_whatever_the_thread_count() {
        let setup =
            Setup::from_args(&args(&["--duration", "1.5", "--dt", "1e-3"]).unwrap()).unwrap();
        let one = run_ensemble(&setup, 1).unwrap();
        let two = run_ensemble(&setup, 2).unwrap();
        assert_eq!(one.members.len(), 9);
        let single = simulate(&setup, None, None).unwrap();
        // the given robot is the plain run, bit for bit
        assert_eq!(one.members[0].robot, "as given");
        assert_eq!(one.members[0].outcome.metrics, single.metrics);
        for (a, b) in one.members.iter().zip(&two.members) {
            assert_eq!(a.robot, b.robot);
            assert_eq!(a.outcome.metrics, b.outcome.metrics, "{}", a.robot);
        }
        // the perturbations reach the runs, and the spread is of them
        let d: Vec<f64> = one
            .members
            .iter()
            .map(|m| m.outcome.metrics.distance_m)
            .collect();
        assert!(d.iter().any(|x| *x != d[0]), "the members differ: {d:?}");
        let s = one.spread.distance_m.expect("finite distances");
        assert_eq!(s.n, 9);
        assert!(s.min <= s.mean && s.mean <= s.max && s.min < s.max);
        assert_eq!(s, Spread::of(&d).unwrap());
        assert!(one.spread.mean_displacement_m <= s.mean + 1e-15);
    }

    #[test]
    fn a_metric_that_is_not_finite_for_one_member_has_no_spread_and_the_others_keep_theirs() {
        let setup =
            Setup::from_args(&args(&["--duration", "0.5", "--dt", "1e-3"]).unwrap()).unwrap();
        let m = simulate(&setup, None, None).unwrap().metrics;
        // a member that did not move: zero distance, infinite stroke per distance
        let still = LocomotionMetrics {
            distance_m: 0.0,
            net_displacement_m: [0.0; 2],
            stroke_per_distance: f64::INFINITY,
            ..m.clone()
        };
        let s = spreads(&[&m, &m, &still], false);
        assert!(s.along_heading_m.is_none());
        assert!(s.stroke_per_distance.is_none());
        let d = s.distance_m.expect("finite distances");
        assert_eq!((d.n, d.min, d.max), (3, 0.0, m.distance_m));
        assert!(s.path_length_m.is_some() && s.tip_overs.is_some());
        let json = serde_json::to_value(&s).unwrap();
        assert!(json["stroke_per_distance"].is_null(), "{json}");
    }

    #[test]
    fn a_robot_with_one_friction_coefficient_runs_as_an_ensemble() {
        let mut setup =
            Setup::from_args(&args(&["--duration", "0.2", "--dt", "1e-3"]).unwrap()).unwrap();
        let p = sixbar_model::RobotParams {
            static_friction: 0.7,
            dynamic_friction: 0.7,
            ..Default::default()
        };
        setup.robot = Robot::new(p).unwrap();
        let e = run_ensemble(&setup, 2).unwrap();
        assert_eq!(e.members.len(), 9);
    }

    #[test]
    fn the_ensemble_writes_no_trajectory_or_recording() {
        for bad in [
            &["--ensemble", "--out", "x.csv"][..],
            &["--ensemble", "--record", "x.log"],
            &["--ensemble", "--bench"],
        ] {
            let e = args(bad).expect_err("refused");
            assert_eq!(
                e.kind(),
                clap::error::ErrorKind::ArgumentConflict,
                "{bad:?}"
            );
        }
    }
}
