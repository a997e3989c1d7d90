//! The six-bar robot as a [`World`]: topology of the model crate, placement on a hull face,
//! settling, sensors and ground truth.

use nalgebra::UnitQuaternion;
use serde::Serialize;
use sixbar_hal::{ActuatorReading, BAR_COUNT, BankCommand, BankReadings, ImuReading, Status};
use sixbar_model::hull::Hull;
use sixbar_model::{
    CORRECTED_STRINGS, NODE_COUNT, NodeMatrix, PreloadPose, Robot, STRING_COUNT, table2_nodes,
};

use crate::config::PlantConfig;
use crate::imu;
use crate::world::{BarSpec, ServoMode, StringSpec, V3, World, WorldConfig};
use crate::{CommandRejected, PlantError};

/// The default resting face, 0-based: n5, n11, n12. Bar L6 (n11-n12) lies horizontally on the
/// ground and n5 is the third support: the paper's robot is "oriented on its side" with "the
/// bar which is always in horizontal contact with the ground" actuated (section 3.1), and
/// Table 4 opens by extending L6 (and L1). Of the two faces that contain L6 this is the one
/// the model crate names as the paper's pose; it is also mirror-symmetric about the world
/// `x = 0` plane (n11 <-> n12), which the symmetry test uses.
pub const DEFAULT_REST_FACE: [usize; 3] = [4, 10, 11];

/// Ground truth of one instant.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Snapshot {
    /// Plant time (us); 0 at the end of [`Plant::settle`] (the gait start).
    pub time_us: u64,
    /// Node positions (m), `n1..n12`.
    pub nodes_m: [[f64; 3]; NODE_COUNT],
    /// Node velocities (m/s).
    pub velocities_m_s: [[f64; 3]; NODE_COUNT],
    /// Bar lengths `|n_b - n_a|` (m), `L1..L6`.
    pub bar_lengths_m: [f64; BAR_COUNT],
    /// Largest difference between a bar's length and its actuator's joint coordinate (m).
    pub bar_length_error_m: f64,
    /// Servo setpoints (m).
    pub actuator_targets_m: [f64; BAR_COUNT],
    /// Actuator forces averaged over the last control period (N, positive pushes apart).
    pub actuator_forces_n: [f64; BAR_COUNT],
    /// Actuator status bits (as in the readings).
    pub actuator_status: [u8; BAR_COUNT],
    /// String tensions (N), `S1..S24` of the corrected network.
    pub string_tensions_n: [f64; STRING_COUNT],
    /// Strings shorter than their rest length (slack for a cable; pushing if bidirectional).
    pub string_slack: [bool; STRING_COUNT],
    /// Ground normal force per node (N).
    pub contact_normal_n: [f64; NODE_COUNT],
    /// Ground friction force per node (N, world frame).
    pub contact_friction_n: [[f64; 3]; NODE_COUNT],
    /// Number of bar-bar contacts and their largest normal force (N).
    pub bar_contacts: (usize, f64),
    /// Centre of mass (m).
    pub com_m: [f64; 3],
    /// Centre-of-mass velocity (m/s).
    pub com_velocity_m_s: [f64; 3],
    /// Bit `i`: node `n_{i+1}` touches the ground.
    pub ground_contact: u16,
    /// Kinetic energy (J).
    pub kinetic_energy_j: f64,
    /// Potential energy: gravity (relative to `z = 0`) plus strings and contacts (J).
    pub potential_energy_j: f64,
}

/// What [`Plant::settle`] found.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SettleReport {
    /// `2d - l` of the model (m): zero for a symmetric self-equilibrium; 0.22 m for Table 3.
    pub table2_equilibrium_residual_m: f64,
    /// Largest unbalanced force on a node in the Table 2 pose with every string at its preload:
    /// the part of the four string forces that the bar (axial only) cannot react (N).
    pub table2_max_unbalanced_force_n: f64,
    /// Time of the free (weightless) relaxation of the Table 2 shape (s).
    pub relax_time_s: f64,
    /// Time on the ground until still (s).
    pub settle_time_s: f64,
    /// Both phases ended by the speed criterion, not the time limit.
    pub converged: bool,
    /// Largest node speed at the end (m/s).
    pub max_node_speed_m_s: f64,
    /// Distance between the two parallel bars of each plane (midpoint to midpoint) after
    /// settling: XQY (L1-L2), ZQY (L3-L4), ZQX (L5-L6); 200 mm in Table 2 (m).
    pub bar_pair_spacing_m: [f64; 3],
    /// The same spacings after the free relaxation, before the robot was put down (m).
    pub relaxed_bar_pair_spacing_m: [f64; 3],
    /// String lengths after settling (m).
    pub string_lengths_m: [f64; STRING_COUNT],
    /// String tensions after settling (N).
    pub string_tensions_n: [f64; STRING_COUNT],
    /// Strings shorter than their rest length.
    pub slack_strings: usize,
    /// Actuator forces after settling (N).
    pub actuator_forces_n: [f64; BAR_COUNT],
    /// Face asked to be put down first (0-based).
    pub rest_face: [usize; 3],
    /// Face actually put down (0-based): the rest face, or, when the relaxation changed the
    /// hull so that it is no longer a face (tension-only cables contract to the self-stressed
    /// form), the relaxed hull's face whose outward normal is closest to the rest face's.
    pub placed_face: [usize; 3],
    /// Nodes touching the ground after settling (0-based).
    pub contact_nodes: Vec<usize>,
    /// Whether the nodes touching the ground are exactly the rest face.
    pub contact_is_rest_face: bool,
    /// Height of the centre of mass (m).
    pub com_height_m: f64,
    /// Sum of the ground reactions (N): balances the weight at rest.
    pub ground_reaction_n: [f64; 3],
    /// Weight of the robot (N).
    pub weight_n: f64,
    /// Actuator faults latched while settling (e.g. a collapsing structure back-driving a bar
    /// into an end stop); they are cleared before the gait starts.
    pub faults_cleared: usize,
}

/// The simulated robot.
#[derive(Clone, Debug)]
pub struct Plant {
    robot: Robot,
    config: PlantConfig,
    world: World,
    gravity: V3,
    reference: Vec<V3>,
    rest_face: [usize; 3],
    time_us: u64,
    pending_us: u64,
    substeps: u32,
    commands_rejected: u64,
}

fn columns(nodes: &NodeMatrix) -> Vec<V3> {
    (0..NODE_COUNT)
        .map(|i| nodes.column(i).into_owned())
        .collect()
}

fn matrix(nodes: &[V3]) -> NodeMatrix {
    NodeMatrix::from_fn(|r, c| nodes[c][r])
}

fn pair_spacings(x: &[V3]) -> [f64; 3] {
    core::array::from_fn(|p| {
        let m1 = (x[4 * p] + x[4 * p + 1]) * 0.5;
        let m2 = (x[4 * p + 2] + x[4 * p + 3]) * 0.5;
        (m2 - m1).norm()
    })
}

/// Unit normal of the triangle `face` of `nodes`, pointing away from their centre of mass.
fn outward_normal(nodes: &[V3], face: [usize; 3]) -> V3 {
    let c = nodes.iter().sum::<V3>() / nodes.len() as f64;
    let [a, b, d] = face;
    let n = (nodes[b] - nodes[a])
        .cross(&(nodes[d] - nodes[a]))
        .normalize();
    if n.dot(&((nodes[a] + nodes[b] + nodes[d]) / 3.0 - c)) < 0.0 {
        -n
    } else {
        n
    }
}

/// The face of the hull of `nodes` to put down for the requested `rest` triple: the triple
/// itself if it is a hull face, else the hull face whose outward normal is closest to the
/// triple's (oriented away from the centre of mass); the triple if the hull is degenerate.
fn placement_face(nodes: &[V3], rest: [usize; 3]) -> [usize; 3] {
    let m = matrix(nodes);
    let Some(hull) = Hull::of_any(&m) else {
        return rest;
    };
    if let Some(f) = hull.find(rest) {
        return f.0;
    }
    let n = outward_normal(nodes, rest);
    hull.faces()
        .iter()
        .map(|f| (f.normal(&m).dot(&n), f.0))
        .filter(|(cos, _)| cos.is_finite())
        .max_by(|x, y| x.0.total_cmp(&y.0))
        .map_or(rest, |(_, f)| f)
}

/// Rotates `nodes` so that the outward normal of the triangle `face` points down, then shifts
/// them so that the face's nodes sit at height `radius` and the centre of mass is above the
/// origin. The rotation is the smallest one that does it.
fn place_on_face(nodes: &[V3], face: [usize; 3], radius: f64) -> Vec<V3> {
    let c = nodes.iter().sum::<V3>() / nodes.len() as f64;
    let [a, b, d] = face;
    let n = outward_normal(nodes, face);
    let down = -V3::z();
    let q = UnitQuaternion::rotation_between(&n, &down)
        .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&V3::x_axis(), core::f64::consts::PI));
    let mut out: Vec<V3> = nodes.iter().map(|p| q * (p - c)).collect();
    let zf = (out[a].z + out[b].z + out[d].z) / 3.0;
    let com = out.iter().sum::<V3>() / out.len() as f64;
    let shift = V3::new(-com.x, -com.y, radius - zf);
    for p in &mut out {
        *p += shift;
    }
    out
}

impl Plant {
    /// Builds the robot in the Table 2 pose, resting on `config.rest_face` (or
    /// [`DEFAULT_REST_FACE`]) with the bars retracted and the strings at their preload. Call
    /// [`Plant::settle`] before the gait: the Table 2 pose is not an equilibrium.
    pub fn new(robot: Robot, config: PlantConfig) -> Result<Self, PlantError> {
        config.validate()?;
        let p = *robot.params();
        p.validate()?;
        let hull = Hull::of(robot.nodes()).ok_or(PlantError::DegenerateHull)?;
        let want = config.rest_face.unwrap_or(DEFAULT_REST_FACE);
        // a rest face is a face of the Table 2 hull or, for strings prestressed in the
        // self-stressed form (which the robot contracts to before it is put down), of that form's
        let relaxed_hull = match config.preload_pose() {
            PreloadPose::Table2 => None,
            PreloadPose::SelfStressed => {
                Hull::of_any(&table2_nodes(0.5 * p.bar_length_m, p.bar_length_m))
            }
        };
        // a face asked for must be one the robot can rest on: with strings prestressed in the
        // self-stressed form, one of the form it contracts to (the default is replaced by the
        // nearest, see `settle`)
        if let (Some(face), Some(h)) = (config.rest_face, relaxed_hull)
            && face.iter().all(|&n| n < NODE_COUNT)
            && h.find(face).is_none()
        {
            let mut valid: Vec<[usize; 3]> = h.faces().iter().map(|f| f.sorted()).collect();
            valid.sort_unstable();
            return Err(PlantError::RestFaceNotOnRelaxedForm { face, valid });
        }
        let known =
            hull.find(want).is_some() || relaxed_hull.is_some_and(|h| h.find(want).is_some());
        if !known {
            // the faces it can rest on: the self-stressed form's where cables contract it
            let faces = match &relaxed_hull {
                Some(h) => h.faces(),
                None => hull.faces(),
            };
            let mut valid: Vec<[usize; 3]> = faces.iter().map(|f| f.sorted()).collect();
            valid.sort_unstable();
            valid.dedup();
            return Err(PlantError::UnknownRestFace {
                face: want,
                default: config.rest_face.is_none(),
                valid,
            });
        }
        let reference = columns(robot.nodes());
        let positions = place_on_face(&reference, placement_face(&reference, want), p.bar_radius_m);
        let bars = vec![
            BarSpec {
                mass_kg: p.bar_mass_kg,
                min_length_m: p.bar_length_m,
                max_length_m: p.bar_max_length_m,
                radius_m: p.bar_radius_m,
                fixed: false,
            };
            BAR_COUNT
        ];
        let rest = config.string_rest_length_m(&p);
        let strings = CORRECTED_STRINGS
            .iter()
            .map(|&nodes| StringSpec {
                nodes,
                stiffness_n_per_m: p.string_stiffness_n_per_m,
                damping_n_s_per_m: p.string_damping_n_s_per_m,
                rest_length_m: rest,
            })
            .collect();
        let g = p.gravity_m_per_s2;
        let gravity = V3::new(
            g * config.ground_slope_rad.sin(),
            0.0,
            -g * config.ground_slope_rad.cos(),
        );
        let wc = WorldConfig {
            gravity_m_s2: gravity,
            string_law: config.string_law,
            actuator: config.actuator,
            ground: config.ground,
            bar_contact: config.bar_contact,
            friction: config.friction,
            static_mu: p.static_friction,
            dynamic_mu: p.dynamic_friction,
            solver_iterations: config.solver_iterations,
            dt_s: config.control_period_us as f64 * 1e-6 / config.substeps() as f64,
        };
        let world = World::new(bars, strings, positions, wc)?;
        Ok(Self {
            robot,
            substeps: config.substeps(),
            config,
            world,
            gravity,
            reference,
            rest_face: want,
            time_us: 0,
            pending_us: 0,
            commands_rejected: 0,
        })
    }

    /// The paper's robot with the default configuration.
    pub fn paper() -> Self {
        Self::new(Robot::paper(), PlantConfig::default())
            .expect("the default configuration is valid")
    }

    /// The robot.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }
    /// The configuration.
    pub fn config(&self) -> &PlantConfig {
        &self.config
    }
    /// The physics world (read only).
    pub fn world(&self) -> &World {
        &self.world
    }
    /// The resting face requested (0-based).
    pub fn rest_face(&self) -> [usize; 3] {
        self.rest_face
    }
    /// Plant time (us).
    pub fn time_us(&self) -> u64 {
        self.time_us
    }
    /// Commands refused so far.
    pub fn commands_rejected(&self) -> u64 {
        self.commands_rejected
    }
    /// Physics substeps per control period.
    pub fn substeps_per_period(&self) -> u32 {
        self.substeps
    }

    /// Largest unbalanced node force in the Table 2 pose with every string at its preload (N).
    pub fn table2_unbalanced_force_n(&self) -> f64 {
        let x = &self.reference;
        let t = self.robot.params().string_preload_n;
        let mut f = vec![V3::zeros(); NODE_COUNT];
        for &(i, j) in &CORRECTED_STRINGS {
            let e = (x[j] - x[i]).normalize() * t;
            f[i] += e;
            f[j] -= e;
        }
        (0..NODE_COUNT)
            .map(|i| {
                let k = i / 2;
                let u = (x[2 * k + 1] - x[2 * k]).normalize();
                (f[i] - u * f[i].dot(&u)).norm()
            })
            .fold(0.0, f64::max)
    }

    fn max_speed(&self) -> f64 {
        self.world
            .velocities()
            .iter()
            .map(|v| v.norm())
            .fold(0.0, f64::max)
    }

    /// Runs whole periods until no node is faster than the settle speed (after at least
    /// `min_s`) or `max_s` elapsed; returns (time, converged).
    fn run_until_still(&mut self, min_s: f64, max_s: f64) -> (f64, bool) {
        let period_s = self.config.control_period_us as f64 * 1e-6;
        let mut t = 0.0;
        while t < max_s {
            self.world.step_period(period_s, self.substeps);
            t += period_s;
            if t >= min_s && self.max_speed() < self.config.settle_speed_m_s {
                return (t, true);
            }
        }
        (t, false)
    }

    /// Whether every node position and velocity is finite: false once the integration has
    /// diverged (a step too coarse for the robot, e.g. stiff strings on light bars).
    pub fn is_finite(&self) -> bool {
        self.world
            .positions()
            .iter()
            .chain(self.world.velocities())
            .all(|v| v.iter().all(|c| c.is_finite()))
    }

    /// Relaxes the structure and puts it down before the gait:
    /// 1. weightless and without ground, the Table 2 shape relaxes (actuators holding the
    ///    retracted length) until still: the prestress of Table 3 is not self-balanced;
    /// 2. the relaxed shape is placed on the rest face (the hull face of the same three nodes),
    ///    at rest, touching the ground, and settles under gravity until still;
    /// 3. the plant clock restarts at 0 (the gait start) with the setpoints at the settled
    ///    lengths and any actuator fault latched while settling cleared (and counted).
    pub fn settle(&mut self) -> SettleReport {
        let residual_force = self.table2_unbalanced_force_n();
        let max_s = self.config.settle_max_s;
        // 1. free relaxation
        let cfg = *self.world.config();
        {
            let c = self.world.config_mut();
            c.gravity_m_s2 = V3::zeros();
            c.ground = None;
        }
        let zero = vec![V3::zeros(); NODE_COUNT];
        let x0 = self.world.positions().to_vec();
        self.world.set_state(&x0, &zero);
        let (relax_t, relax_ok) = self.run_until_still(0.05, max_s);
        let relaxed = self.world.positions().to_vec();
        let relaxed_spacing = pair_spacings(&relaxed);
        // 2. put down on the rest face and settle
        let face = placement_face(&relaxed, self.rest_face);
        let placed = place_on_face(&relaxed, face, self.robot.params().bar_radius_m);
        *self.world.config_mut() = cfg;
        self.world.set_state(&placed, &zero);
        let (settle_t, settle_ok) = self.run_until_still(0.2, max_s);
        // 3. gait start
        let faults_cleared = self
            .world
            .actuators()
            .iter()
            .filter(|a| a.fault.is_some())
            .count();
        self.world.reset_faults();
        self.world.set_time(0.0);
        self.time_us = 0;
        self.pending_us = 0;
        let x = self.world.positions().to_vec();
        for k in 0..BAR_COUNT {
            let l = (x[2 * k + 1] - x[2 * k]).norm();
            self.world.set_target(k, l);
        }
        let snap = self.snapshot();
        let contact_nodes: Vec<usize> = (0..NODE_COUNT)
            .filter(|&i| snap.ground_contact & (1 << i) != 0)
            .collect();
        let mut sorted_face = self.rest_face;
        sorted_face.sort_unstable();
        let string_lengths_m = core::array::from_fn(|s| {
            (x[CORRECTED_STRINGS[s].1] - x[CORRECTED_STRINGS[s].0]).norm()
        });
        let reaction = self
            .world
            .node_contacts()
            .iter()
            .fold(V3::zeros(), |acc, c| {
                acc + V3::z() * c.normal_n + c.friction_n
            });
        SettleReport {
            table2_equilibrium_residual_m: self.robot.params().symmetric_equilibrium_residual_m(),
            table2_max_unbalanced_force_n: residual_force,
            relax_time_s: relax_t,
            settle_time_s: settle_t,
            converged: relax_ok && settle_ok,
            max_node_speed_m_s: self.max_speed(),
            bar_pair_spacing_m: pair_spacings(&x),
            relaxed_bar_pair_spacing_m: relaxed_spacing,
            string_lengths_m,
            string_tensions_n: snap.string_tensions_n,
            slack_strings: snap.string_slack.iter().filter(|&&s| s).count(),
            actuator_forces_n: snap.actuator_forces_n,
            rest_face: self.rest_face,
            placed_face: face,
            contact_is_rest_face: contact_nodes == sorted_face,
            contact_nodes,
            com_height_m: snap.com_m[2],
            ground_reaction_n: [reaction.x, reaction.y, reaction.z],
            weight_n: self.world.total_mass() * self.gravity.norm(),
            faults_cleared,
        }
    }

    /// Sets the six servo setpoints. Refused as a whole (nothing applied) when a target is not
    /// finite or lies outside the stroke by more than the command tolerance.
    pub fn apply_command(&mut self, cmd: &BankCommand) -> Result<(), CommandRejected> {
        let p = self.robot.params();
        let tol = self.config.actuator.command_tolerance_m;
        for (bar, &t) in cmd.target_length_m.iter().enumerate() {
            let reason = if !t.is_finite() {
                Some("is not finite")
            } else if (t as f64) < p.bar_length_m - tol {
                Some("is below the retracted length")
            } else if (t as f64) > p.bar_max_length_m + tol {
                Some("is above the extended length")
            } else {
                None
            };
            if let Some(reason) = reason {
                self.commands_rejected += 1;
                return Err(CommandRejected {
                    bar,
                    target_m: t,
                    reason,
                });
            }
        }
        for (k, &t) in cmd.target_length_m.iter().enumerate() {
            self.world.set_target(k, t as f64);
        }
        Ok(())
    }

    /// Advances the physics by `duration_us`, in whole control periods of
    /// `control_period_us / dt` substeps each; a remainder shorter than a period is carried
    /// over to the next call.
    pub fn advance(&mut self, duration_us: u64) {
        let period = self.config.control_period_us;
        let period_s = period as f64 * 1e-6;
        self.pending_us += duration_us;
        while self.pending_us >= period {
            self.world.step_period(period_s, self.substeps);
            self.pending_us -= period;
            self.time_us += period;
        }
    }

    /// Replaces the state: node positions (m) and velocities (m/s), `n1..n12`. The bar lengths
    /// must lie in the stroke; they become the setpoints. Friction anchors are released.
    pub fn set_state(
        &mut self,
        nodes_m: &[[f64; 3]; NODE_COUNT],
        velocities_m_s: &[[f64; 3]; NODE_COUNT],
    ) -> Result<(), PlantError> {
        if nodes_m
            .iter()
            .chain(velocities_m_s.iter())
            .flatten()
            .any(|c| !c.is_finite())
        {
            return Err(PlantError::Topology(
                "node positions and velocities must be finite",
            ));
        }
        let p = self.robot.params();
        let x: Vec<V3> = nodes_m.iter().map(|n| V3::from(*n)).collect();
        let v: Vec<V3> = velocities_m_s.iter().map(|n| V3::from(*n)).collect();
        for k in 0..BAR_COUNT {
            let l = (x[2 * k + 1] - x[2 * k]).norm();
            if l < p.bar_length_m - 1e-9 || l > p.bar_max_length_m + 1e-9 {
                return Err(PlantError::Topology("a bar length is outside its stroke"));
            }
        }
        self.world.set_state(&x, &v);
        Ok(())
    }

    /// Translates the robot horizontally (m). The physics is invariant to it (the ground is
    /// uniform); the result differs only by rounding, which shows how sensitive a run is.
    pub fn translate_horizontally(&mut self, dx: f64, dy: f64) {
        self.world.translate_horizontally(dx, dy);
    }

    /// Engages (holds every bar at its current length, `BRAKED`) or releases the brakes.
    pub fn set_brakes(&mut self, on: bool) {
        self.world.set_brakes(on);
    }

    /// Clears latched actuator faults (the bars then follow their setpoints again).
    pub fn reset_faults(&mut self) {
        self.world.reset_faults();
    }

    fn status(&self, k: usize) -> Status {
        let a = &self.world.actuators()[k];
        let b = &self.world.bars()[k];
        let ap = &self.config.actuator;
        let (x, v) = (self.world.positions(), self.world.velocities());
        let len = (x[2 * k + 1] - x[2 * k]).norm();
        let rate = (v[2 * k + 1] - v[2 * k]).dot(&((x[2 * k + 1] - x[2 * k]) / len));
        Status(Status::HOMED)
            .with(Status::MOVING, rate.abs() > ap.moving_threshold_m_s)
            .with(
                Status::AT_MIN_STOP,
                len <= b.min_length_m + ap.stop_tolerance_m,
            )
            .with(
                Status::AT_MAX_STOP,
                len >= b.max_length_m - ap.stop_tolerance_m,
            )
            .with(
                Status::OVER_FORCE,
                a.saturated_in_period
                    || matches!(a.mode, ServoMode::Saturated { .. })
                    || a.fault == Some(sixbar_hal::ErrorKind::OverForce),
            )
            .with(Status::BRAKED, a.braked || a.fault.is_some())
            .with(Status::FAULT, a.fault.is_some())
    }

    fn contact_bits(&self) -> u16 {
        self.world
            .node_contacts()
            .iter()
            .enumerate()
            .fold(
                0u16,
                |bits, (i, c)| if c.touching { bits | (1 << i) } else { bits },
            )
    }

    /// What the robot's sensors report: measured bar lengths and actuator forces (f32), status
    /// bits, end-cap ground contacts and the IMU (see `imu` in `docs/plant.md`).
    pub fn readings(&self) -> BankReadings {
        let x = self.world.positions();
        let acts = self.world.actuators();
        let imu = imu::measure(&self.world, &self.reference);
        let f = |v: V3| [v.x as f32, v.y as f32, v.z as f32];
        BankReadings {
            time_us: self.time_us,
            actuators: core::array::from_fn(|k| ActuatorReading {
                length_m: (x[2 * k + 1] - x[2 * k]).norm() as f32,
                force_n: acts[k].force_n as f32,
                status: self.status(k),
            }),
            ground_contact: self.contact_bits(),
            imu: ImuReading {
                orientation_wxyz: imu.orientation_wxyz.map(|c| c as f32),
                angular_rate_rad_s: f(imu.rate_body),
                specific_force_m_s2: f(imu.specific_force_body),
            },
        }
    }

    /// The ground truth of the current instant.
    pub fn snapshot(&self) -> Snapshot {
        let w = &self.world;
        let x = w.positions();
        let v = w.velocities();
        let acts = w.actuators();
        let arr = |p: &V3| [p.x, p.y, p.z];
        let mut tensions = [0.0; STRING_COUNT];
        let mut slack = [false; STRING_COUNT];
        for (s, (t, sl)) in w.string_tensions().enumerate() {
            tensions[s] = t;
            slack[s] = sl;
        }
        let bar_lengths_m: [f64; BAR_COUNT] =
            core::array::from_fn(|k| (x[2 * k + 1] - x[2 * k]).norm());
        let bar_length_error_m = (0..BAR_COUNT)
            .map(|k| (bar_lengths_m[k] - acts[k].length_m).abs())
            .fold(0.0, f64::max);
        let contacts = w.node_contacts();
        let bc = w.bar_contacts();
        let ke = w.kinetic_energy();
        Snapshot {
            time_us: self.time_us,
            nodes_m: core::array::from_fn(|i| arr(&x[i])),
            velocities_m_s: core::array::from_fn(|i| arr(&v[i])),
            bar_lengths_m,
            bar_length_error_m,
            actuator_targets_m: core::array::from_fn(|k| acts[k].target_m),
            actuator_forces_n: core::array::from_fn(|k| acts[k].force_n),
            actuator_status: core::array::from_fn(|k| self.status(k).0),
            string_tensions_n: tensions,
            string_slack: slack,
            contact_normal_n: core::array::from_fn(|i| contacts[i].normal_n),
            contact_friction_n: core::array::from_fn(|i| arr(&contacts[i].friction_n)),
            bar_contacts: (bc.len(), bc.iter().map(|c| c.normal_n).fold(0.0, f64::max)),
            com_m: arr(&w.com()),
            com_velocity_m_s: arr(&w.com_velocity()),
            ground_contact: self.contact_bits(),
            kinetic_energy_j: ke,
            potential_energy_j: w.gravity_energy() + w.elastic_energy(),
        }
    }
}
