//! The multibody core, independent of the six-bar topology (tests build one or two bars with it).
//!
//! # Formulation (see `docs/plant.md`)
//! * Coordinates: the 3-D positions `x` and velocities `v` of the `2 n` nodes; bar `k` joins
//!   nodes `2k` (start, `a`) and `2k + 1` (end, `b`), as in Skelton's class-1 tensegrity
//!   dynamics.
//! * Mass: each bar is a uniform rod of mass `m` whose material stretches uniformly with the
//!   prismatic actuator, so its kinetic energy is exactly
//!   `T = m/6 (|v_a|^2 + |v_b|^2 + v_a.v_b)`: the consistent mass matrix `m/6 [[2, 1], [1, 2]]`,
//!   constant in node coordinates, giving the right mass, centre of mass and the inertia
//!   `m l^2 / 12` of a uniform rod at every length `l`.
//! * Bar length: the holonomic, rheonomic constraint `|x_b - x_a| = l_k(t)` with `l_k` the
//!   actuator's joint coordinate; its Lagrange multiplier is the actuator force. While the
//!   servo holds (force below its limit) the length is kinematic; when the force limit is
//!   exceeded the length becomes a free coordinate loaded by the limit force ("saturated").
//! * Integrator (per substep `h`): symplectic Euler for the conservative forces (string
//!   elasticity, gravity) with SHAKE/RATTLE projection of the bar lengths (exact, closed form per
//!   bar since bars share no node); string damping, contact normal forces (stiffness linearised)
//!   and friction are solved implicitly at velocity level by projected Gauss-Seidel with the
//!   rod mobility, so the stiff, heavily damped elements do not limit the step.

use nalgebra::{Matrix2, Vector2, Vector3};
use sixbar_hal::ErrorKind;

use crate::config::{ActuatorParams, ContactParams, FrictionParams, StringLaw};
use crate::PlantError;

/// 3-vector (m, m/s, N).
pub type V3 = Vector3<f64>;

/// ADAMS `STEP(x, x0, h0, x1, h1)` (eq. 24 of the paper), cubic.
pub fn step(x: f64, x0: f64, h0: f64, x1: f64, h1: f64) -> f64 {
    if x <= x0 {
        h0
    } else if x >= x1 {
        h1
    } else {
        let u = (x - x0) / (x1 - x0);
        h0 + (h1 - h0) * u * u * (3.0 - 2.0 * u)
    }
}

/// One bar: a uniform rod with an actuated length and a capsule of radius `radius_m` around it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BarSpec {
    /// Mass (kg).
    pub mass_kg: f64,
    /// Retracted end stop (m).
    pub min_length_m: f64,
    /// Extended end stop (m).
    pub max_length_m: f64,
    /// Capsule radius, also the radius of the spherical end caps (m).
    pub radius_m: f64,
    /// An immovable bar (infinite mass), for tests.
    pub fixed: bool,
}

/// One string: a spring-damper between two nodes of different bars.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StringSpec {
    /// Start and end node.
    pub nodes: (usize, usize),
    /// Stiffness (N/m).
    pub stiffness_n_per_m: f64,
    /// Damping (N s/m).
    pub damping_n_s_per_m: f64,
    /// Rest length (m).
    pub rest_length_m: f64,
}

/// Parameters of a [`World`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WorldConfig {
    /// Gravity vector (m/s^2).
    pub gravity_m_s2: V3,
    /// String law.
    pub string_law: StringLaw,
    /// Actuators.
    pub actuator: ActuatorParams,
    /// Ground plane `z = 0` (`None`: no ground).
    pub ground: Option<ContactParams>,
    /// Bar-bar contact (`None`: none).
    pub bar_contact: Option<ContactParams>,
    /// Friction transition velocities and bar-bar coefficient.
    pub friction: FrictionParams,
    /// Ground static friction coefficient.
    pub static_mu: f64,
    /// Ground dynamic friction coefficient.
    pub dynamic_mu: f64,
    /// Gauss-Seidel sweeps per substep.
    pub solver_iterations: u32,
    /// Substep (s).
    pub dt_s: f64,
}

/// State of a bar's servo.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ServoMode {
    /// The servo holds the commanded length trajectory (force below its limit).
    Locked,
    /// The force limit is exceeded: the bar is back-driven while the servo pushes
    /// (`pushing = true`: pushing the ends apart) with its limit force.
    Saturated {
        /// Direction of the limit force.
        pushing: bool,
    },
}

/// One actuator: servo setpoint, joint coordinate and force.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Actuator {
    /// Setpoint (m), inside the stroke.
    pub target_m: f64,
    /// Joint coordinate = bar length (m).
    pub length_m: f64,
    /// Commanded stroke rate during the current control period (m/s).
    pub rate_m_s: f64,
    /// Servo mode.
    pub mode: ServoMode,
    /// Axial force averaged over the last control period (N, positive pushes the ends apart).
    pub force_n: f64,
    /// Axial force of the last substep (N).
    pub force_step_n: f64,
    /// Whether the force limit was active at any time in the last control period.
    pub saturated_in_period: bool,
    /// Continuous time in saturation (s).
    pub saturated_s: f64,
    /// Latched fault (cleared by [`World::reset_faults`]). A faulted actuator holds its length.
    pub fault: Option<ErrorKind>,
    /// Brake engaged: the bar holds its length whatever the setpoint.
    pub braked: bool,
    impulse_step: f64,
    impulse_period: f64,
}

/// Ground contact state of one node.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct NodeContact {
    /// Stick anchor (x, y) while sticking.
    pub anchor: Option<[f64; 2]>,
    /// Normal force of the last substep (N).
    pub normal_n: f64,
    /// Friction force of the last substep (N, in the ground plane).
    pub friction_n: V3,
    /// Whether the end cap touches the ground.
    pub touching: bool,
    friction_row: Option<usize>,
}

/// A bar-bar contact of the last substep.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BarContact {
    /// The two bars.
    pub bars: (usize, usize),
    /// Distance between the bar axes (m).
    pub distance_m: f64,
    /// Normal force (N).
    pub normal_n: f64,
    /// Friction force magnitude (N).
    pub friction_n: f64,
}

#[derive(Clone, Copy, Debug, Default)]
struct StringCache {
    e: V3,
    elastic: f64,
    active: bool,
    damping_impulse: f64,
}

/// A unit impulse along a direction at one point of a bar: the velocity changes it causes on
/// the bar's two nodes (`W J`, the rod mobility applied to the generalized impulse) and the
/// actuator impulse it causes.
#[derive(Clone, Copy, Debug)]
struct PointResp {
    /// Start node of the bar (`2k`).
    a: usize,
    /// Parameter of the point along the bar (0: start node, 1: end node).
    s: f64,
    ra: V3,
    rb: V3,
    bar: usize,
    act: f64,
}

impl PointResp {
    /// Velocity of the point along `dir`.
    #[inline]
    fn vel(&self, v: &[V3], dir: &V3) -> f64 {
        if self.s == 0.0 {
            dir.dot(&v[self.a])
        } else if self.s == 1.0 {
            dir.dot(&v[self.a + 1])
        } else {
            dir.dot(&(v[self.a] * (1.0 - self.s) + v[self.a + 1] * self.s))
        }
    }
    /// Velocity response of the point itself to the unit impulse.
    #[inline]
    fn point_resp(&self) -> V3 {
        self.ra * (1.0 - self.s) + self.rb * self.s
    }
    #[inline]
    fn apply(&self, v: &mut [V3], lam: f64) {
        v[self.a] += self.ra * lam;
        v[self.a + 1] += self.rb * lam;
    }
}

#[derive(Clone, Copy, Debug)]
struct StringRow {
    s: usize,
    e: V3,
    /// Unit impulse `+e` at the start node and at the end node; a tension impulse `lam` is
    /// `+lam e` at the start and `-lam e` at the end.
    pi: PointResp,
    pj: PointResp,
    inv_eff: f64,
    ch: f64,
    lo: f64,
    lam: f64,
}

#[derive(Clone, Copy, Debug)]
struct NormalRow {
    /// Normal from B to A (up for the ground); impulse `+lam n` on A, `-lam n` on B.
    n: V3,
    pa: PointResp,
    pb: Option<PointResp>,
    /// Node for ground rows (`usize::MAX` for bar-bar).
    node: usize,
    inv_eff: f64,
    hf0: f64,
    hb: f64,
    lam: f64,
}

#[derive(Clone, Copy, Debug)]
struct FrictionRow {
    normal: usize,
    t1: V3,
    t2: V3,
    pa: [PointResp; 2],
    pb: Option<[PointResp; 2]>,
    /// `K^-1` (sliding: drive the slip velocity to zero) or `(I + b K)^-1` (sticking: the
    /// stiction spring-damper, implicit), `K` the tangential mobility.
    m_inv: Matrix2<f64>,
    /// Sticking: `h k e` (spring impulse of the anchor offset `e`) and `b = h (h k + c)`.
    stick: Option<(Vector2<f64>, f64)>,
    mu: f64,
    lam: Vector2<f64>,
}

impl FrictionRow {
    #[inline]
    fn rel_vel(&self, v: &[V3]) -> Vector2<f64> {
        let mut vt = Vector2::new(self.pa[0].vel(v, &self.t1), self.pa[1].vel(v, &self.t2));
        if let Some(pb) = &self.pb {
            vt -= Vector2::new(pb[0].vel(v, &self.t1), pb[1].vel(v, &self.t2));
        }
        vt
    }
}

const GROUND: usize = usize::MAX;

/// The simulated mechanical system.
#[derive(Clone, Debug)]
pub struct World {
    cfg: WorldConfig,
    bars: Vec<BarSpec>,
    strings: Vec<StringSpec>,
    x: Vec<V3>,
    v: Vec<V3>,
    act: Vec<Actuator>,
    contact: Vec<NodeContact>,
    bar_contacts: Vec<BarContact>,
    time_s: f64,
    // per-substep scratch, kept to avoid allocation
    u: Vec<V3>,
    im: Vec<f64>,
    locked: Vec<bool>,
    scache: Vec<StringCache>,
    srows: Vec<StringRow>,
    nrows: Vec<NormalRow>,
    frows: Vec<FrictionRow>,
    forces: Vec<V3>,
    /// Centre-of-mass acceleration over the last substep (m/s^2).
    com_accel: V3,
}

impl World {
    /// Builds a world at rest. `positions` has two nodes per bar; every bar's length must lie
    /// within its stroke (it becomes the actuator's setpoint).
    pub fn new(
        bars: Vec<BarSpec>,
        strings: Vec<StringSpec>,
        positions: Vec<V3>,
        cfg: WorldConfig,
    ) -> Result<Self, PlantError> {
        if positions.len() != 2 * bars.len() {
            return Err(PlantError::Topology("need exactly two nodes per bar"));
        }
        if positions.iter().any(|p| !p.iter().all(|c| c.is_finite())) {
            return Err(PlantError::Topology("node positions must be finite"));
        }
        for s in &strings {
            let (i, j) = s.nodes;
            if i >= positions.len() || j >= positions.len() {
                return Err(PlantError::Topology("string node out of range"));
            }
            if i / 2 == j / 2 {
                return Err(PlantError::Topology("a string must join two different bars"));
            }
            if !(s.stiffness_n_per_m.is_finite() && s.stiffness_n_per_m >= 0.0)
                || !(s.damping_n_s_per_m.is_finite() && s.damping_n_s_per_m >= 0.0)
                || !(s.rest_length_m.is_finite() && s.rest_length_m > 0.0)
            {
                return Err(PlantError::Topology("string parameters must be finite, >= 0, rest length > 0"));
            }
        }
        let mut act = Vec::with_capacity(bars.len());
        for (k, b) in bars.iter().enumerate() {
            if !(b.mass_kg.is_finite() && b.mass_kg > 0.0 && b.radius_m.is_finite() && b.radius_m > 0.0) {
                return Err(PlantError::Topology("bar mass and radius must be finite and > 0"));
            }
            if !(b.min_length_m > 0.0 && b.max_length_m >= b.min_length_m && b.max_length_m.is_finite()) {
                return Err(PlantError::Topology("bar stroke must satisfy 0 < min <= max"));
            }
            let l = (positions[2 * k + 1] - positions[2 * k]).norm();
            let tol = 1e-9;
            if l < b.min_length_m - tol || l > b.max_length_m + tol {
                return Err(PlantError::Topology("initial bar length outside its stroke"));
            }
            act.push(Actuator {
                target_m: l,
                length_m: l,
                rate_m_s: 0.0,
                mode: ServoMode::Locked,
                force_n: 0.0,
                force_step_n: 0.0,
                saturated_in_period: false,
                saturated_s: 0.0,
                fault: None,
                braked: false,
                impulse_step: 0.0,
                impulse_period: 0.0,
            });
        }
        let n = positions.len();
        let nb = bars.len();
        let ns = strings.len();
        Ok(Self {
            cfg,
            bars,
            strings,
            v: vec![V3::zeros(); n],
            x: positions,
            act,
            contact: vec![NodeContact::default(); n],
            bar_contacts: Vec::new(),
            time_s: 0.0,
            u: vec![V3::zeros(); nb],
            im: vec![0.0; nb],
            locked: vec![true; nb],
            scache: vec![StringCache::default(); ns],
            srows: Vec::with_capacity(ns),
            nrows: Vec::with_capacity(n + 16),
            frows: Vec::with_capacity(n + 16),
            forces: Vec::with_capacity(n),
            com_accel: V3::zeros(),
        })
    }

    /// Configuration.
    pub fn config(&self) -> &WorldConfig {
        &self.cfg
    }
    /// Mutable configuration (e.g. to switch gravity or ground between phases).
    pub fn config_mut(&mut self) -> &mut WorldConfig {
        &mut self.cfg
    }
    /// Bars.
    pub fn bars(&self) -> &[BarSpec] {
        &self.bars
    }
    /// Strings.
    pub fn strings(&self) -> &[StringSpec] {
        &self.strings
    }
    /// Node positions (m).
    pub fn positions(&self) -> &[V3] {
        &self.x
    }
    /// Node velocities (m/s).
    pub fn velocities(&self) -> &[V3] {
        &self.v
    }
    /// Actuators.
    pub fn actuators(&self) -> &[Actuator] {
        &self.act
    }
    /// Ground contact state per node.
    pub fn node_contacts(&self) -> &[NodeContact] {
        &self.contact
    }
    /// Bar-bar contacts of the last substep.
    pub fn bar_contacts(&self) -> &[BarContact] {
        &self.bar_contacts
    }
    /// Simulated time (s) since the world was built or [`World::set_time`].
    pub fn time_s(&self) -> f64 {
        self.time_s
    }
    /// Sets the simulated time.
    pub fn set_time(&mut self, t: f64) {
        self.time_s = t;
    }
    /// Centre-of-mass acceleration over the last substep (m/s^2).
    pub fn com_acceleration(&self) -> V3 {
        self.com_accel
    }

    /// Replaces the state: positions (bar lengths must be in the stroke; they become the
    /// setpoints) and velocities. Contact anchors are cleared.
    pub fn set_state(&mut self, x: &[V3], v: &[V3]) {
        self.x.copy_from_slice(x);
        self.v.copy_from_slice(v);
        for (k, a) in self.act.iter_mut().enumerate() {
            let l = (x[2 * k + 1] - x[2 * k]).norm();
            a.length_m = l;
            a.target_m = l.clamp(self.bars[k].min_length_m, self.bars[k].max_length_m);
            a.rate_m_s = 0.0;
            a.mode = ServoMode::Locked;
        }
        for c in &mut self.contact {
            *c = NodeContact::default();
        }
    }

    /// Sets bar `k`'s servo setpoint (clamped to the stroke; non-finite ignored).
    pub fn set_target(&mut self, k: usize, length_m: f64) {
        if let (Some(a), Some(b)) = (self.act.get_mut(k), self.bars.get(k)) {
            if length_m.is_finite() {
                a.target_m = length_m.clamp(b.min_length_m, b.max_length_m);
            }
        }
    }

    /// Engages or releases the brakes of every bar.
    pub fn set_brakes(&mut self, on: bool) {
        for a in &mut self.act {
            a.braked = on;
        }
    }

    /// Clears latched actuator faults.
    pub fn reset_faults(&mut self) {
        for a in &mut self.act {
            a.fault = None;
            a.saturated_s = 0.0;
        }
    }

    /// Total mass (kg).
    pub fn total_mass(&self) -> f64 {
        self.bars.iter().map(|b| b.mass_kg).sum()
    }

    /// Centre of mass (m): each rod's midpoint weighted by its mass.
    pub fn com(&self) -> V3 {
        let mut c = V3::zeros();
        for (k, b) in self.bars.iter().enumerate() {
            c += (self.x[2 * k] + self.x[2 * k + 1]) * (0.5 * b.mass_kg);
        }
        c / self.total_mass()
    }

    /// Centre-of-mass velocity (m/s).
    pub fn com_velocity(&self) -> V3 {
        let mut c = V3::zeros();
        for (k, b) in self.bars.iter().enumerate() {
            c += (self.v[2 * k] + self.v[2 * k + 1]) * (0.5 * b.mass_kg);
        }
        c / self.total_mass()
    }

    /// Kinetic energy `sum m/6 (|v_a|^2 + |v_b|^2 + v_a.v_b)` (J).
    pub fn kinetic_energy(&self) -> f64 {
        self.bars
            .iter()
            .enumerate()
            .map(|(k, b)| {
                let (va, vb) = (self.v[2 * k], self.v[2 * k + 1]);
                b.mass_kg / 6.0 * (va.norm_squared() + vb.norm_squared() + va.dot(&vb))
            })
            .sum()
    }

    /// Gravitational potential energy relative to the origin (J).
    pub fn gravity_energy(&self) -> f64 {
        -self.total_mass() * self.cfg.gravity_m_s2.dot(&self.com())
    }

    /// Elastic energy of strings and contacts (J).
    pub fn elastic_energy(&self) -> f64 {
        let mut e = 0.0;
        for s in &self.strings {
            let l = (self.x[s.nodes.1] - self.x[s.nodes.0]).norm();
            let ext = l - s.rest_length_m;
            if ext > 0.0 || self.cfg.string_law == StringLaw::Bidirectional {
                e += 0.5 * s.stiffness_n_per_m * ext * ext;
            }
        }
        let cp = |p: &ContactParams, d: f64| p.stiffness * d.powf(p.exponent + 1.0) / (p.exponent + 1.0);
        if let Some(g) = &self.cfg.ground {
            for (i, p) in self.x.iter().enumerate() {
                let d = self.bars[i / 2].radius_m - p.z;
                if d > 0.0 {
                    e += cp(g, d);
                }
            }
        }
        if let Some(bc) = &self.cfg.bar_contact {
            for c in &self.bar_contacts {
                let d = self.bars[c.bars.0].radius_m + self.bars[c.bars.1].radius_m - c.distance_m;
                if d > 0.0 {
                    e += cp(bc, d);
                }
            }
        }
        e
    }

    /// Tension of every string in the current state (N): elastic force at the current length
    /// plus the damping force of the last substep.
    pub fn string_tensions(&self) -> impl Iterator<Item = (f64, bool)> + '_ {
        self.strings.iter().zip(self.scache.iter()).map(move |(s, c)| {
            let l = (self.x[s.nodes.1] - self.x[s.nodes.0]).norm();
            let ext = l - s.rest_length_m;
            let slack = ext <= 0.0;
            let elastic = match self.cfg.string_law {
                StringLaw::Bidirectional => s.stiffness_n_per_m * ext,
                StringLaw::TensionOnly if slack => 0.0,
                StringLaw::TensionOnly => s.stiffness_n_per_m * ext,
            };
            let damping = if c.active { c.damping_impulse / self.cfg.dt_s } else { 0.0 };
            let t = elastic + damping;
            let t = if self.cfg.string_law == StringLaw::TensionOnly { t.max(0.0) } else { t };
            (t, slack)
        })
    }

    // ---- mobility of the rods -------------------------------------------------------------

    /// Applies generalized impulses `ja`, `jb` to the nodes of bar `k` with the rod's mobility
    /// `W` (the consistent-mass inverse `2/m [[2, -1], [-1, 2]]`, minus the axial part while
    /// the servo holds the length: the actuator reacts it, its impulse is accumulated, and the
    /// length rate is unchanged).
    #[inline]
    fn apply_bar(&mut self, k: usize, ja: V3, jb: V3) {
        let (dva, dvb, lam) = self.response(k, ja, jb);
        self.v[2 * k] += dva;
        self.v[2 * k + 1] += dvb;
        self.act[k].impulse_step += lam;
    }

    /// Velocity changes of the two nodes of bar `k` for generalized impulses `ja`, `jb`, and the
    /// actuator impulse they cause.
    #[inline]
    fn response(&self, k: usize, ja: V3, jb: V3) -> (V3, V3, f64) {
        let im = self.im[k];
        let mut dva = (ja * 2.0 - jb) * im;
        let mut dvb = (jb * 2.0 - ja) * im;
        let mut lam = 0.0;
        if self.locked[k] && im > 0.0 {
            let u = self.u[k];
            lam = 0.5 * (ja - jb).dot(&u);
            let c = u * (3.0 * im * lam);
            dva -= c;
            dvb += c;
        }
        (dva, dvb, lam)
    }

    /// The response to a unit impulse along `dir` at parameter `s` of bar `k`.
    #[inline]
    fn point_resp(&self, k: usize, s: f64, dir: V3) -> PointResp {
        let (ra, rb, act) = self.response(k, dir * (1.0 - s), dir * s);
        PointResp { a: 2 * k, s, ra, rb, bar: k, act }
    }

    #[inline]
    fn node_resp(&self, i: usize, dir: V3) -> PointResp {
        self.point_resp(i / 2, (i % 2) as f64, dir)
    }

    // ---- time stepping --------------------------------------------------------------------

    /// Advances one control period of `period_s` in `substeps` equal substeps. The servo moves
    /// each bar linearly from its length at the period start to its setpoint within the period
    /// (one period of lag), no faster than the actuator's speed limit.
    pub fn step_period(&mut self, period_s: f64, substeps: u32) {
        let vmax = self.cfg.actuator.max_speed_m_s;
        for (k, a) in self.act.iter_mut().enumerate() {
            a.impulse_period = 0.0;
            a.saturated_in_period = false;
            let hold = a.braked || a.fault.is_some() || self.bars[k].fixed;
            a.rate_m_s = if hold { 0.0 } else { ((a.target_m - a.length_m) / period_s).clamp(-vmax, vmax) };
        }
        for _ in 0..substeps {
            self.substep();
        }
        for a in &mut self.act {
            a.force_n = a.impulse_period / period_s;
        }
    }

    /// One physics substep of `cfg.dt_s`.
    pub fn substep(&mut self) {
        let h = self.cfg.dt_s;
        let nb = self.bars.len();
        let v_com0 = self.com_velocity();
        for k in 0..nb {
            let d = self.x[2 * k + 1] - self.x[2 * k];
            let l = d.norm();
            self.u[k] = d / l;
            let b = &self.bars[k];
            self.im[k] = if b.fixed { 0.0 } else { 2.0 / b.mass_kg };
            self.locked[k] = self.act[k].mode == ServoMode::Locked;
            self.act[k].impulse_step = 0.0;
        }

        // 1. explicit conservative forces -> kick
        self.kick(h);

        // 2. the servo imposes the bar length rate of this period
        for k in 0..nb {
            if self.locked[k] && self.im[k] > 0.0 {
                let u = self.u[k];
                let rel = (self.v[2 * k + 1] - self.v[2 * k]).dot(&u);
                let dl = self.act[k].rate_m_s - rel;
                self.v[2 * k] -= u * (0.5 * dl);
                self.v[2 * k + 1] += u * (0.5 * dl);
                self.act[k].impulse_step += self.bars[k].mass_kg / 12.0 * dl;
            }
        }

        // 3. implicit velocity solve: damping, contacts, friction
        self.build_rows(h);
        self.solve_rows();
        self.store_contact_forces(h);

        // 4. drift and length projection
        self.drift_and_project(h);

        // 5. actuator forces and mode changes, friction stick/slip
        self.update_actuators(h);
        self.update_friction_states();

        self.com_accel = (self.com_velocity() - v_com0) / h;
        self.time_s += h;
    }

    fn kick(&mut self, h: f64) {
        let g = self.cfg.gravity_m_s2;
        let law = self.cfg.string_law;
        let mut forces = core::mem::take(&mut self.forces);
        forces.clear();
        for b in &self.bars {
            let w = g * (0.5 * b.mass_kg);
            forces.push(w);
            forces.push(w);
        }
        for (s, c) in self.strings.iter().zip(self.scache.iter_mut()) {
            let (i, j) = s.nodes;
            let d = self.x[j] - self.x[i];
            let l = d.norm();
            let e = d / l;
            let ext = l - s.rest_length_m;
            let (active, el) = match law {
                StringLaw::Bidirectional => (true, s.stiffness_n_per_m * ext),
                StringLaw::TensionOnly if ext > 0.0 => (true, s.stiffness_n_per_m * ext),
                StringLaw::TensionOnly => (false, 0.0),
            };
            *c = StringCache { e, elastic: el, active, damping_impulse: 0.0 };
            let fe = e * el;
            forces[i] += fe;
            forces[j] -= fe;
        }
        let fmax = self.cfg.actuator.max_force_n;
        for k in 0..self.bars.len() {
            if let ServoMode::Saturated { pushing } = self.act[k].mode {
                let f = if pushing { fmax } else { -fmax };
                let fa = self.u[k] * f;
                forces[2 * k] -= fa;
                forces[2 * k + 1] += fa;
                self.act[k].impulse_step += f * h;
            }
        }
        for k in 0..self.bars.len() {
            let (fa, fb) = (forces[2 * k] * h, forces[2 * k + 1] * h);
            self.apply_bar(k, fa, fb);
        }
        self.forces = forces;
    }

    fn build_rows(&mut self, h: f64) {
        self.srows.clear();
        self.nrows.clear();
        self.frows.clear();
        let law = self.cfg.string_law;
        for si in 0..self.strings.len() {
            let (s, c) = (self.strings[si], self.scache[si]);
            if !c.active || s.damping_n_s_per_m == 0.0 {
                continue;
            }
            let (i, j) = s.nodes;
            let pi = self.node_resp(i, c.e);
            let pj = self.node_resp(j, c.e);
            let inv_eff = c.e.dot(&pi.point_resp()) + c.e.dot(&pj.point_resp());
            let lo = if law == StringLaw::TensionOnly { -c.elastic * h } else { f64::NEG_INFINITY };
            self.srows.push(StringRow { s: si, e: c.e, pi, pj, inv_eff, ch: s.damping_n_s_per_m * h, lo, lam: 0.0 });
        }
        if let Some(g) = self.cfg.ground {
            let (mu_s, mu_d) = (self.cfg.static_mu, self.cfg.dynamic_mu);
            let fr = self.cfg.friction;
            for i in 0..self.x.len() {
                let k = i / 2;
                let d = self.bars[k].radius_m - self.x[i].z;
                if d <= 0.0 || self.im[k] == 0.0 {
                    continue;
                }
                let (hf0, hb) = impact_terms(&g, d, h);
                let n = V3::z();
                let pa = self.node_resp(i, n);
                let ni = self.nrows.len();
                self.nrows.push(NormalRow { n, pa, pb: None, node: i, inv_eff: pa.point_resp().z, hf0, hb, lam: 0.0 });
                if mu_s > 0.0 || mu_d > 0.0 {
                    let vt = Vector2::new(self.v[i].x, self.v[i].y);
                    // stiction spring: mu_s N at the largest stiction deformation
                    let (stick, mu) = match self.contact[i].anchor {
                        Some(a) => {
                            let off = Vector2::new(self.x[i].x - a[0], self.x[i].y - a[1]);
                            let k = mu_s * (hf0 / h).max(1e-3) / fr.stiction_deformation_m;
                            (Some((off, k)), mu_s)
                        }
                        None => (
                            None,
                            step(vt.norm(), fr.stiction_velocity_m_s, mu_s, fr.transition_velocity_m_s, mu_d),
                        ),
                    };
                    let pa = [self.node_resp(i, V3::x()), self.node_resp(i, V3::y())];
                    self.push_friction(ni, V3::x(), V3::y(), pa, None, stick, mu, h);
                }
            }
        }
        self.bar_contacts.clear();
        if let Some(bc) = self.cfg.bar_contact {
            let nb = self.bars.len();
            for ka in 0..nb {
                for kb in (ka + 1)..nb {
                    if self.im[ka] == 0.0 && self.im[kb] == 0.0 {
                        continue;
                    }
                    let (ra, rb) = (self.bars[ka].radius_m, self.bars[kb].radius_m);
                    let (pa, qa, pb, qb) = (self.x[2 * ka], self.x[2 * ka + 1], self.x[2 * kb], self.x[2 * kb + 1]);
                    let reach = 0.5 * ((qa - pa).norm() + (qb - pb).norm()) + ra + rb;
                    if ((pa + qa) - (pb + qb)).norm_squared() * 0.25 > reach * reach {
                        continue;
                    }
                    let (s, t, ca, cb) = closest_segments(&pa, &qa, &pb, &qb);
                    let dv = ca - cb;
                    let dist = dv.norm();
                    let pen = ra + rb - dist;
                    if pen <= 0.0 {
                        continue;
                    }
                    let n = if dist > 1e-12 {
                        dv / dist
                    } else {
                        let c = self.u[ka].cross(&self.u[kb]);
                        if c.norm() > 1e-12 { c.normalize() } else { V3::z() }
                    };
                    let (hf0, hb) = impact_terms(&bc, pen, h);
                    let (ra_, rb_) = (self.point_resp(ka, s, n), self.point_resp(kb, t, n));
                    let inv_eff = n.dot(&ra_.point_resp()) + n.dot(&rb_.point_resp());
                    let ni = self.nrows.len();
                    self.nrows.push(NormalRow { n, pa: ra_, pb: Some(rb_), node: GROUND, inv_eff, hf0, hb, lam: 0.0 });
                    self.bar_contacts.push(BarContact { bars: (ka, kb), distance_m: dist, normal_n: 0.0, friction_n: 0.0 });
                    let mu = self.cfg.friction.bar_bar_mu;
                    if mu > 0.0 {
                        let t1 = n.cross(&if n.x.abs() < 0.9 { V3::x() } else { V3::y() }).normalize();
                        let t2 = n.cross(&t1);
                        let pa = [self.point_resp(ka, s, t1), self.point_resp(ka, s, t2)];
                        let pb = [self.point_resp(kb, t, t1), self.point_resp(kb, t, t2)];
                        self.push_friction(ni, t1, t2, pa, Some(pb), None, mu, h);
                    }
                }
            }
        }
    }

    /// Adds a friction row. `stick = Some((e, k))`: the contact sticks to an anchor at offset
    /// `e` through a spring of stiffness `k` with critical damping (implicit); `None`: it slides
    /// (Coulomb, the slip velocity is driven to zero within the friction bound).
    #[allow(clippy::too_many_arguments)]
    fn push_friction(
        &mut self,
        normal: usize,
        t1: V3,
        t2: V3,
        pa: [PointResp; 2],
        pb: Option<[PointResp; 2]>,
        stick: Option<(Vector2<f64>, f64)>,
        mu: f64,
        h: f64,
    ) {
        // K = velocity response along (t1, t2) to unit impulses along (t1, t2): A's plus B's
        let mut r1 = pa[0].point_resp();
        let mut r2 = pa[1].point_resp();
        if let Some(pb) = &pb {
            r1 += pb[0].point_resp();
            r2 += pb[1].point_resp();
        }
        let k = Matrix2::new(t1.dot(&r1), t1.dot(&r2), t2.dot(&r1), t2.dot(&r2));
        let (m, stick) = match stick {
            None => (k, None),
            Some((e, kt)) => {
                let m_eff = 2.0 / k.trace().max(f64::MIN_POSITIVE);
                let c = 2.0 * (kt * m_eff).sqrt();
                let b = h * (h * kt + c);
                (Matrix2::identity() + k * b, Some((e * (h * kt), b)))
            }
        };
        if let Some(m_inv) = m.try_inverse() {
            self.frows.push(FrictionRow { normal, t1, t2, pa, pb, m_inv, stick, mu, lam: Vector2::zeros() });
        }
    }

    #[inline]
    fn solve_string(&mut self, r: usize) {
        let row = &self.srows[r];
        let ldot = row.pj.vel(&self.v, &row.e) - row.pi.vel(&self.v, &row.e);
        let delta = (row.ch * ldot - row.lam) / (1.0 + row.ch * row.inv_eff);
        let new = (row.lam + delta).max(row.lo);
        let d = new - row.lam;
        if d != 0.0 {
            row.pi.apply(&mut self.v, d);
            row.pj.apply(&mut self.v, -d);
            self.srows[r].lam = new;
        }
    }

    #[inline]
    fn solve_normal(&mut self, r: usize) {
        let row = &self.nrows[r];
        let mut rel = row.pa.vel(&self.v, &row.n);
        if let Some(pb) = &row.pb {
            rel -= pb.vel(&self.v, &row.n);
        }
        let delta = (row.hf0 - row.hb * rel - row.lam) / (1.0 + row.hb * row.inv_eff);
        let new = (row.lam + delta).max(0.0);
        let d = new - row.lam;
        if d != 0.0 {
            row.pa.apply(&mut self.v, d);
            if let Some(pb) = &row.pb {
                pb.apply(&mut self.v, -d);
            }
            self.nrows[r].lam = new;
        }
    }

    #[inline]
    fn solve_friction(&mut self, r: usize) {
        let row = &self.frows[r];
        let vt = row.rel_vel(&self.v);
        let mut new = match row.stick {
            None => row.lam - row.m_inv * vt,
            Some((hke, b)) => row.lam + row.m_inv * (-hke - vt * b - row.lam),
        };
        let bound = row.mu * self.nrows[row.normal].lam;
        let m = new.norm();
        if m > bound {
            new *= if m > 0.0 { bound / m } else { 0.0 };
        }
        let d = new - row.lam;
        if d != Vector2::zeros() {
            row.pa[0].apply(&mut self.v, d.x);
            row.pa[1].apply(&mut self.v, d.y);
            if let Some(pb) = &row.pb {
                pb[0].apply(&mut self.v, -d.x);
                pb[1].apply(&mut self.v, -d.y);
            }
            self.frows[r].lam = new;
        }
    }

    /// Symmetric projected Gauss-Seidel: forward and backward sweeps alternate, so that no row
    /// order is privileged (mirror-symmetric motions stay symmetric).
    fn solve_rows(&mut self) {
        let (ns, nn, nf) = (self.srows.len(), self.nrows.len(), self.frows.len());
        for it in 0..self.cfg.solver_iterations {
            if it % 2 == 0 {
                for r in 0..ns {
                    self.solve_string(r);
                }
                for r in 0..nn {
                    self.solve_normal(r);
                }
                for r in 0..nf {
                    self.solve_friction(r);
                }
            } else {
                for r in (0..nf).rev() {
                    self.solve_friction(r);
                }
                for r in (0..nn).rev() {
                    self.solve_normal(r);
                }
                for r in (0..ns).rev() {
                    self.solve_string(r);
                }
            }
        }
        // actuator reactions of the accumulated impulses
        let act = &mut self.act;
        let mut add = |p: &PointResp, lam: f64| act[p.bar].impulse_step += p.act * lam;
        for r in &self.srows {
            add(&r.pi, r.lam);
            add(&r.pj, -r.lam);
            self.scache[r.s].damping_impulse = r.lam;
        }
        for r in &self.nrows {
            add(&r.pa, r.lam);
            if let Some(pb) = &r.pb {
                add(pb, -r.lam);
            }
        }
        for r in &self.frows {
            add(&r.pa[0], r.lam.x);
            add(&r.pa[1], r.lam.y);
            if let Some(pb) = &r.pb {
                add(&pb[0], -r.lam.x);
                add(&pb[1], -r.lam.y);
            }
        }
    }

    fn store_contact_forces(&mut self, h: f64) {
        for c in &mut self.contact {
            c.normal_n = 0.0;
            c.friction_n = V3::zeros();
            c.touching = false;
            c.friction_row = None;
        }
        for (fi, f) in self.frows.iter().enumerate() {
            let node = self.nrows[f.normal].node;
            if node != GROUND {
                self.contact[node].friction_n = (f.t1 * f.lam.x + f.t2 * f.lam.y) / h;
                self.contact[node].friction_row = Some(fi);
            }
        }
        let mut bc = 0;
        let mut fi = 0;
        for (ri, r) in self.nrows.iter().enumerate() {
            if r.node != GROUND {
                self.contact[r.node].normal_n = r.lam / h;
                self.contact[r.node].touching = true;
            } else {
                self.bar_contacts[bc].normal_n = r.lam / h;
                while fi < self.frows.len() && self.frows[fi].normal < ri {
                    fi += 1;
                }
                if fi < self.frows.len() && self.frows[fi].normal == ri {
                    self.bar_contacts[bc].friction_n = self.frows[fi].lam.norm() / h;
                }
                bc += 1;
            }
        }
    }

    fn drift_and_project(&mut self, h: f64) {
        for k in 0..self.bars.len() {
            if self.im[k] == 0.0 {
                self.v[2 * k] = V3::zeros();
                self.v[2 * k + 1] = V3::zeros();
                continue;
            }
            let (a, b) = (2 * k, 2 * k + 1);
            self.x[a] += self.v[a] * h;
            self.x[b] += self.v[b] * h;
            let (lmin, lmax) = (self.bars[k].min_length_m, self.bars[k].max_length_m);
            let m12 = self.bars[k].mass_kg / 12.0;
            if self.locked[k] {
                let target = (self.act[k].length_m + h * self.act[k].rate_m_s).clamp(lmin, lmax);
                // SHAKE along the old axis: |d + 2 mu u| = target
                let u = self.u[k];
                let d = self.x[b] - self.x[a];
                let du = d.dot(&u);
                let disc = du * du - d.norm_squared() + target * target;
                let (corr_a, corr_b) = if disc >= 0.0 {
                    let mu = 0.5 * (-du + disc.sqrt());
                    (u * -mu, u * mu)
                } else {
                    let l = d.norm();
                    let c = d * (0.5 * (target - l) / l);
                    (-c, c)
                };
                self.x[a] += corr_a;
                self.x[b] += corr_b;
                self.v[a] += corr_a / h;
                self.v[b] += corr_b / h;
                self.act[k].impulse_step += m12 * (corr_b - corr_a).dot(&u) / h;
                // RATTLE: the length rate along the new axis is the servo's
                let un = (self.x[b] - self.x[a]) / target;
                let rel = (self.v[b] - self.v[a]).dot(&un);
                let rate = if (target <= lmin && self.act[k].rate_m_s < 0.0) || (target >= lmax && self.act[k].rate_m_s > 0.0)
                {
                    0.0
                } else {
                    self.act[k].rate_m_s
                };
                let dl = rate - rel;
                self.v[a] -= un * (0.5 * dl);
                self.v[b] += un * (0.5 * dl);
                self.act[k].impulse_step += m12 * dl;
                self.act[k].length_m = target;
            } else {
                let d = self.x[b] - self.x[a];
                let l = d.norm();
                let clamped = l.clamp(lmin, lmax);
                if clamped != l {
                    // back-driven into an end stop: the stop takes the load
                    let c = d * (0.5 * (clamped - l) / l);
                    self.x[a] -= c;
                    self.x[b] += c;
                    let un = d / l;
                    let rel = (self.v[b] - self.v[a]).dot(&un);
                    self.v[a] += un * (0.5 * rel);
                    self.v[b] -= un * (0.5 * rel);
                    self.act[k].impulse_step -= m12 * rel;
                    self.act[k].mode = ServoMode::Locked;
                    self.act[k].fault = Some(ErrorKind::EndStop);
                    self.act[k].rate_m_s = 0.0;
                }
                self.act[k].length_m = clamped;
            }
        }
    }

    fn update_actuators(&mut self, h: f64) {
        let ap = self.cfg.actuator;
        for k in 0..self.bars.len() {
            if self.im[k] == 0.0 {
                continue;
            }
            let b = self.bars[k];
            let a = &mut self.act[k];
            let f = a.impulse_step / h;
            a.force_step_n = f;
            a.impulse_period += a.impulse_step;
            match a.mode {
                ServoMode::Locked => {
                    let at_min = a.length_m <= b.min_length_m + 1e-12 && a.rate_m_s <= 0.0;
                    let at_max = a.length_m >= b.max_length_m - 1e-12 && a.rate_m_s >= 0.0;
                    let held = (at_min && f > 0.0) || (at_max && f < 0.0) || a.braked || a.fault.is_some();
                    if f.abs() > ap.max_force_n && !held {
                        a.mode = ServoMode::Saturated { pushing: f > 0.0 };
                    }
                }
                ServoMode::Saturated { pushing } => {
                    let (i, j) = (2 * k, 2 * k + 1);
                    let rate = (self.v[j] - self.v[i]).dot(&((self.x[j] - self.x[i]) / a.length_m));
                    if (pushing && rate >= a.rate_m_s) || (!pushing && rate <= a.rate_m_s) {
                        a.mode = ServoMode::Locked;
                    }
                }
            }
            if matches!(a.mode, ServoMode::Saturated { .. }) || f.abs() > ap.max_force_n && !a.braked {
                a.saturated_in_period |= matches!(a.mode, ServoMode::Saturated { .. });
            }
            if matches!(a.mode, ServoMode::Saturated { .. }) {
                a.saturated_s += h;
                if a.saturated_s > ap.over_force_fault_s && a.fault.is_none() {
                    a.fault = Some(ErrorKind::OverForce);
                    a.mode = ServoMode::Locked;
                    a.rate_m_s = 0.0;
                }
            } else {
                a.saturated_s = 0.0;
            }
        }
    }

    fn update_friction_states(&mut self) {
        let vs = self.cfg.friction.stiction_velocity_m_s;
        for i in 0..self.x.len() {
            let c = self.contact[i];
            let Some(fi) = c.friction_row else {
                // not touching, or no friction: nothing to stick to
                self.contact[i].anchor = None;
                continue;
            };
            let f = &self.frows[fi];
            let clamped = f.lam.norm() >= f.mu * self.nrows[f.normal].lam * (1.0 - 1e-9);
            let vt = Vector2::new(self.v[i].x, self.v[i].y).norm();
            let c = &mut self.contact[i];
            match c.anchor {
                Some(_) if clamped => c.anchor = None,
                Some(_) => {}
                None if !clamped && vt < vs => c.anchor = Some([self.x[i].x, self.x[i].y]),
                None => {}
            }
        }
    }
}

/// `h F(d)` and `h (c(d) + h dF/dd)` of the IMPACT law at penetration `d`: the elastic force is
/// linearised about `d` so that the contact is integrated implicitly.
fn impact_terms(p: &ContactParams, d: f64, h: f64) -> (f64, f64) {
    // d^(e-1), with the common Hertz exponent 1.5 as a square root
    let pe1 = if p.exponent == 1.5 { d.sqrt() } else { d.powf(p.exponent - 1.0) };
    let f0 = p.stiffness * d * pe1;
    let kd = p.stiffness * p.exponent * pe1;
    let c = step(d, 0.0, 0.0, p.damping_depth_m, p.max_damping_n_s_per_m);
    (h * f0, h * (c + h * kd))
}

/// Closest points of segments `p1 q1` and `p2 q2` (Ericson, Real-Time Collision Detection,
/// 5.1.9): parameters `s`, `t` in [0, 1] and the two points.
pub fn closest_segments(p1: &V3, q1: &V3, p2: &V3, q2: &V3) -> (f64, f64, V3, V3) {
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let a = d1.norm_squared();
    let e = d2.norm_squared();
    let f = d2.dot(&r);
    let c = d1.dot(&r);
    let b = d1.dot(&d2);
    let denom = a * e - b * b;
    let mut s = if denom > 1e-14 * a * e { ((b * f - c * e) / denom).clamp(0.0, 1.0) } else { 0.0 };
    let mut t = (b * s + f) / e;
    if t < 0.0 {
        t = 0.0;
        s = (-c / a).clamp(0.0, 1.0);
    } else if t > 1.0 {
        t = 1.0;
        s = ((b - c) / a).clamp(0.0, 1.0);
    }
    (s, t, p1 + d1 * s, p2 + d2 * t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_is_eq_24() {
        assert_eq!(step(-1.0, 0.0, 2.0, 1.0, 5.0), 2.0);
        assert_eq!(step(2.0, 0.0, 2.0, 1.0, 5.0), 5.0);
        assert!((step(0.5, 0.0, 2.0, 1.0, 5.0) - 3.5).abs() < 1e-15);
        assert!((step(0.25, 0.0, 0.0, 1.0, 1.0) - 0.15625).abs() < 1e-15);
    }

    #[test]
    fn closest_points_of_crossing_and_parallel_segments() {
        let (s, t, a, b) = closest_segments(
            &V3::new(-1.0, 0.0, 0.0),
            &V3::new(1.0, 0.0, 0.0),
            &V3::new(0.5, -1.0, 0.3),
            &V3::new(0.5, 1.0, 0.3),
        );
        assert!((s - 0.75).abs() < 1e-12 && (t - 0.5).abs() < 1e-12);
        assert!(((a - b).norm() - 0.3).abs() < 1e-12);
        // parallel, overlapping: distance is the offset
        let (_, _, a, b) = closest_segments(
            &V3::new(0.0, 0.0, 0.0),
            &V3::new(1.0, 0.0, 0.0),
            &V3::new(0.5, 0.2, 0.0),
            &V3::new(1.5, 0.2, 0.0),
        );
        assert!(((a - b).norm() - 0.2).abs() < 1e-12);
        // end to end
        let (s, t, a, b) = closest_segments(
            &V3::new(0.0, 0.0, 0.0),
            &V3::new(1.0, 0.0, 0.0),
            &V3::new(1.5, 0.0, 0.0),
            &V3::new(2.5, 0.0, 0.0),
        );
        assert_eq!((s, t), (1.0, 0.0));
        assert!(((a - b).norm() - 0.5).abs() < 1e-12);
    }
}
