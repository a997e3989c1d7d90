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
//! * Integrator (per substep `h`): symplectic Euler (kick, implicit solve, drift) for the
//!   conservative forces (string elasticity, gravity) with SHAKE/RATTLE projection of the bar lengths (exact, closed form per
//!   bar since bars share no node); string damping, contact normal forces (IMPACT law with its
//!   stiffness linearised), the stiction springs of sticking contacts and the Coulomb friction
//!   of sliding ones are solved implicitly at velocity level in one dense direct solve with the
//!   rod mobility (an active set handles separation, slack cables, break-away and stopping), so
//!   the stiff, heavily damped elements do not limit the step and no iteration order biases the
//!   result.

use nalgebra::{Matrix2, Vector2, Vector3};
use sixbar_hal::ErrorKind;

use crate::PlantError;
use crate::config::{ActuatorParams, ContactParams, FrictionParams, StringLaw};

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
    /// Most active-set passes of the implicit solve per substep.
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
    /// Velocity of the point.
    #[inline]
    fn vel_vec(&self, v: &[V3]) -> V3 {
        v[self.a] * (1.0 - self.s) + v[self.a + 1] * self.s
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
    /// The response to the opposite impulse.
    #[inline]
    fn negated(&self) -> Self {
        Self {
            ra: -self.ra,
            rb: -self.rb,
            act: -self.act,
            ..*self
        }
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
    ch: f64,
    lo: f64,
    lam: f64,
    /// Left the block at its bound (slack cable) in this substep.
    out: bool,
}

#[derive(Clone, Copy, Debug)]
struct NormalRow {
    /// Normal from B to A (up for the ground); impulse `+lam n` on A, `-lam n` on B.
    n: V3,
    pa: PointResp,
    pb: Option<PointResp>,
    /// Node for ground rows (`usize::MAX` for bar-bar).
    node: usize,
    hf0: f64,
    hb: f64,
    lam: f64,
    /// Left the block at its bound (separating contact) in this substep.
    out: bool,
}

impl NormalRow {
    /// The block row's `a` and `K^-1` (`hb` guarded against zero damping).
    fn block_terms(&self) -> (f64, f64) {
        (self.hf0, 1.0 / self.hb.max(1e-300))
    }

    /// The normal impulse of this substep: zero once the contact left the block.
    fn impulse(&self) -> f64 {
        if self.out { 0.0 } else { self.lam.max(0.0) }
    }
}

#[derive(Clone, Copy, Debug)]
struct FrictionRow {
    normal: usize,
    t1: V3,
    t2: V3,
    pa: [PointResp; 2],
    pb: Option<[PointResp; 2]>,
    /// Sticking: `h k e` (spring impulse of the stiction deformation `e`: the offset from the
    /// anchor on the ground, the relative displacement of two bars) and `b = h (h k + c)`; the
    /// row is then part of the block solve.
    stick: Option<(Vector2<f64>, f64)>,
    /// `b` of the stiction spring-damper, for a sliding row that comes to rest.
    b_stick: f64,
    /// Sliding (ground): unit direction of the friction impulse in the ground plane.
    fdir: Vector2<f64>,
    /// Sliding: unit direction of the friction impulse on A (3-D; zero: no friction).
    fdir3: V3,
    /// Sliding (ground): the Coulomb force's turn towards the slip of the end of the substep,
    /// linearised: a damper across the slip, direction, response and `h mu N / |v|`.
    drag: Option<(V3, PointResp, f64)>,
    /// Impulse of the `drag` row.
    drag_lam: f64,
    /// The anchor the row sticks to (ground).
    anchor: Option<[f64; 2]>,
    /// Sticking (bar-bar): the stiction deformation `e` at the start of the substep, in the
    /// tangent plane.
    deformation: V3,
    /// Stick/slip changed in this substep (at most once, no cycling).
    switched: bool,
    mu: f64,
    lam: Vector2<f64>,
}

/// A block-row end on a bar.
#[derive(Clone, Copy, Debug)]
struct BarEnd {
    /// Block row.
    row: usize,
    /// Node of the bar.
    node: usize,
    /// Measured direction `J` and `J . axis`.
    j: V3,
    ju: f64,
    /// Column of `Y` (`usize::MAX`: none) and the friction part `D = G - J` of the applied
    /// direction of a sliding contact's normal row, `D . axis`.
    col: usize,
    d: V3,
    du: f64,
}

/// Which row a block row stands for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum BKind {
    /// String damping row `srows[i]`.
    Str(usize),
    /// Ground normal row `nrows[i]`.
    Nor(usize),
    /// Component `c` of the sticking friction row `frows[i]`.
    Fric(usize, usize),
    /// The damper across the slip of the sliding friction row `frows[i]`.
    Drag(usize),
}

/// A soft row of the direct block solve: impulse `lam = a - k (J v+)`, `J v` the sum of
/// `J . v[node]` over its ends, the impulse applied as `W G^T lam` (`G = J` except the normal row
/// of a sliding contact, which also applies its Coulomb friction: `n + mu f`).
#[derive(Clone, Copy, Debug)]
struct BRow {
    kind: BKind,
    /// (node, J, G) per end: two per bar the row touches.
    ends: [(usize, V3, V3); 4],
    nends: usize,
    resp: [PointResp; 2],
    nresp: usize,
    a: f64,
    inv_k: f64,
}

impl BRow {
    fn new(kind: BKind, a: f64, inv_k: f64) -> Self {
        let z = PointResp {
            a: 0,
            s: 0.0,
            ra: V3::zeros(),
            rb: V3::zeros(),
            bar: 0,
            act: 0.0,
        };
        Self {
            kind,
            ends: [(0, V3::zeros(), V3::zeros()); 4],
            nends: 0,
            resp: [z, z],
            nresp: 0,
            a,
            inv_k,
        }
    }
    /// Reuses this row's storage for a new row (its ends and responses are added next).
    #[inline]
    fn reset(&mut self, kind: BKind, a: f64, inv_k: f64) {
        self.kind = kind;
        self.nends = 0;
        self.nresp = 0;
        self.a = a;
        self.inv_k = inv_k;
    }
    /// The next row of a block being collected into `rows[..*len]`: the storage of row `*len`
    /// is reused if there is one (no copy of the whole row).
    #[inline]
    fn next<'a>(
        rows: &'a mut Vec<BRow>,
        len: &mut usize,
        kind: BKind,
        a: f64,
        inv_k: f64,
    ) -> &'a mut BRow {
        if *len == rows.len() {
            rows.push(BRow::new(kind, a, inv_k));
        }
        let row = &mut rows[*len];
        row.reset(kind, a, inv_k);
        *len += 1;
        row
    }
    /// Adds the point at parameter `s` of a bar with measured direction `j`, applied direction
    /// `g` and the response to `g`.
    fn point(&mut self, s: f64, j: V3, g: V3, resp: PointResp) {
        for (node, w) in [(resp.a, 1.0 - s), (resp.a + 1, s)] {
            if w != 0.0 {
                self.ends[self.nends] = (node, j * w, g * w);
                self.nends += 1;
            }
        }
        self.resp[self.nresp] = resp;
        self.nresp += 1;
    }
    /// [`BRow::point`] at a node (`s` is 0 or 1): one end, no weights.
    #[inline]
    fn node(&mut self, j: V3, g: V3, resp: PointResp) {
        let node = if resp.s == 0.0 { resp.a } else { resp.a + 1 };
        self.ends[self.nends] = (node, j, g);
        self.nends += 1;
        self.resp[self.nresp] = resp;
        self.nresp += 1;
    }
    #[inline]
    fn jv(&self, v: &[V3]) -> f64 {
        self.ends[..self.nends]
            .iter()
            .fold(0.0, |s, (n, j, _)| s + j.dot(&v[*n]))
    }
    #[inline]
    fn apply(&self, v: &mut [V3], lam: f64) {
        for r in &self.resp[..self.nresp] {
            r.apply(v, lam);
        }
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
    /// Per bar pair `(a, b)`, `a < b`, at `a * nb + b`: the stiction deformation (relative
    /// tangential displacement of A against B, m) of a sticking bar-bar contact.
    bar_stick: Vec<Option<V3>>,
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
    /// Rows of the direct block solve and the Cholesky factor of its symmetric part
    /// `S0 = K^-1 + J W J^T` (lower triangle, row-major, row stride `bstride`).
    brows: Vec<BRow>,
    bmat: Vec<f64>,
    /// Row stride of `bmat`: fixed while the block fits, so that the leading rows of the factor
    /// stay in place when later rows change.
    bstride: usize,
    /// The rows the factor in `bmat` was computed for.
    fkinds: Vec<BKind>,
    /// Reciprocals of the diagonal of that factor (the triangular solves multiply by them).
    bdinv: Vec<f64>,
    bres: Vec<f64>,
    /// The sliding contacts' normal rows (`E`), `Q = L^-1 Y` and `P = L^-1 E` (column-major,
    /// `n` per column) and the LU factors of `C = I + P^T Q` (pivots in `cperm`), see
    /// [`World::factor_block`].
    ycols: Vec<usize>,
    ymat: Vec<f64>,
    pmat: Vec<f64>,
    cmat: Vec<f64>,
    cperm: Vec<usize>,
    bsmall: Vec<f64>,
    bscratch: Vec<f64>,
    /// Friction rows whose slip their friction reversed in an active-set pass.
    reversed: Vec<usize>,
    /// Per bar: the block-row ends on it, and those of sliding contacts' normal rows.
    bar_ends: Vec<Vec<BarEnd>>,
    slide_ends: Vec<Vec<BarEnd>>,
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
                return Err(PlantError::Topology(
                    "a string must join two different bars",
                ));
            }
            let ok = |v: f64| v.is_finite() && v >= 0.0;
            if !(ok(s.stiffness_n_per_m)
                && ok(s.damping_n_s_per_m)
                && s.rest_length_m.is_finite()
                && s.rest_length_m > 0.0)
            {
                return Err(PlantError::Topology(
                    "string parameters must be finite, >= 0, rest length > 0",
                ));
            }
        }
        let mut act = Vec::with_capacity(bars.len());
        for (k, b) in bars.iter().enumerate() {
            if !(b.mass_kg.is_finite()
                && b.mass_kg > 0.0
                && b.radius_m.is_finite()
                && b.radius_m > 0.0)
            {
                return Err(PlantError::Topology(
                    "bar mass and radius must be finite and > 0",
                ));
            }
            if !(b.min_length_m > 0.0
                && b.max_length_m >= b.min_length_m
                && b.max_length_m.is_finite())
            {
                return Err(PlantError::Topology(
                    "bar stroke must satisfy 0 < min <= max",
                ));
            }
            let l = (positions[2 * k + 1] - positions[2 * k]).norm();
            let tol = 1e-9;
            if l < b.min_length_m - tol || l > b.max_length_m + tol {
                return Err(PlantError::Topology(
                    "initial bar length outside its stroke",
                ));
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
            bar_stick: vec![None; nb * nb],
            time_s: 0.0,
            u: vec![V3::zeros(); nb],
            im: vec![0.0; nb],
            locked: vec![true; nb],
            scache: vec![StringCache::default(); ns],
            srows: Vec::with_capacity(ns),
            nrows: Vec::with_capacity(n + 16),
            frows: Vec::with_capacity(n + 16),
            forces: Vec::with_capacity(n),
            brows: Vec::with_capacity(ns + 3 * n),
            bmat: vec![0.0; (ns + 3 * n) * (ns + 3 * n)],
            bstride: ns + 3 * n,
            fkinds: Vec::with_capacity(ns + 3 * n),
            bdinv: Vec::with_capacity(ns + 3 * n),
            bres: Vec::with_capacity(ns + 3 * n),
            ycols: Vec::with_capacity(n + 16),
            ymat: Vec::with_capacity(4 * (ns + 3 * n)),
            pmat: Vec::with_capacity(4 * (ns + 3 * n)),
            cmat: Vec::with_capacity(16),
            cperm: Vec::with_capacity(4),
            bsmall: Vec::with_capacity(4),
            bscratch: Vec::with_capacity(4),
            reversed: Vec::with_capacity(16),
            bar_ends: vec![Vec::with_capacity(32); nb],
            slide_ends: vec![Vec::with_capacity(8); nb],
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
        self.bar_stick.fill(None);
    }

    /// Translates the whole system horizontally by (`dx`, `dy`) (m), friction anchors included.
    /// The physics is invariant to it; only the rounding of the coordinates changes.
    pub fn translate_horizontally(&mut self, dx: f64, dy: f64) {
        let d = V3::new(dx, dy, 0.0);
        for p in &mut self.x {
            *p += d;
        }
        for c in &mut self.contact {
            if let Some(a) = &mut c.anchor {
                a[0] += dx;
                a[1] += dy;
            }
        }
    }

    /// Sets bar `k`'s servo setpoint (clamped to the stroke; non-finite ignored).
    pub fn set_target(&mut self, k: usize, length_m: f64) {
        if let (Some(a), Some(b)) = (self.act.get_mut(k), self.bars.get(k))
            && length_m.is_finite()
        {
            a.target_m = length_m.clamp(b.min_length_m, b.max_length_m);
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

    /// Kinetic energy at the synchronized velocity `v + h/2 W f(x)` (J). Symplectic Euler's
    /// velocities lag the positions by half a step (they are the leapfrog's half-step
    /// velocities); with this one, the total energy of a conservative system is conserved to
    /// `O(h^2)` instead of `O(h)`. A diagnostic for energy checks.
    pub fn synchronized_kinetic_energy(&self) -> f64 {
        let mut w = self.clone();
        for k in 0..w.bars.len() {
            let d = w.x[2 * k + 1] - w.x[2 * k];
            w.u[k] = d / d.norm();
            w.im[k] = if w.bars[k].fixed {
                0.0
            } else {
                2.0 / w.bars[k].mass_kg
            };
            w.locked[k] = w.act[k].mode == ServoMode::Locked;
        }
        w.compute_forces();
        w.apply_forces(0.5 * w.cfg.dt_s);
        w.kinetic_energy()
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
        let cp =
            |p: &ContactParams, d: f64| p.stiffness * d.powf(p.exponent + 1.0) / (p.exponent + 1.0);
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
        self.strings
            .iter()
            .zip(self.scache.iter())
            .map(move |(s, c)| {
                let l = (self.x[s.nodes.1] - self.x[s.nodes.0]).norm();
                let ext = l - s.rest_length_m;
                let slack = ext <= 0.0;
                let elastic = match self.cfg.string_law {
                    StringLaw::Bidirectional => s.stiffness_n_per_m * ext,
                    StringLaw::TensionOnly if slack => 0.0,
                    StringLaw::TensionOnly => s.stiffness_n_per_m * ext,
                };
                let damping = if c.active {
                    c.damping_impulse / self.cfg.dt_s
                } else {
                    0.0
                };
                let t = elastic + damping;
                let t = if self.cfg.string_law == StringLaw::TensionOnly {
                    t.max(0.0)
                } else {
                    t
                };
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
    #[inline(always)]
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

    /// The response to a unit impulse along `dir` at parameter `s` of bar `k` (inlined into
    /// its callers: it runs for every row end of every substep).
    #[inline(always)]
    fn point_resp(&self, k: usize, s: f64, dir: V3) -> PointResp {
        let (ra, rb, act) = self.response(k, dir * (1.0 - s), dir * s);
        PointResp {
            a: 2 * k,
            s,
            ra,
            rb,
            bar: k,
            act,
        }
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
            a.rate_m_s = if hold {
                0.0
            } else {
                ((a.target_m - a.length_m) / period_s).clamp(-vmax, vmax)
            };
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

        // 1. conservative forces at x_n: kick (symplectic Euler)
        self.compute_forces();
        self.apply_forces(h);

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
        self.update_bar_stick(h);

        // 4. drift and length projection (SHAKE, RATTLE)
        self.drift_and_project(h);

        // 5. actuator forces and mode changes, friction stick/slip
        self.update_actuators(h);
        self.update_friction_states();

        self.com_accel = (self.com_velocity() - v_com0) / h;
        self.time_s += h;
    }

    /// Node forces of gravity, string elasticity and saturated actuators at the current
    /// positions (also caches each string's direction and elastic force).
    fn compute_forces(&mut self) {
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
            *c = StringCache {
                e,
                elastic: el,
                active,
                damping_impulse: c.damping_impulse,
            };
            let fe = e * el;
            forces[i] += fe;
            forces[j] -= fe;
        }
        let fmax = self.cfg.actuator.max_force_n;
        for k in 0..self.bars.len() {
            if let ServoMode::Saturated { pushing } = self.act[k].mode {
                let d = self.x[2 * k + 1] - self.x[2 * k];
                let fa = d / d.norm() * if pushing { fmax } else { -fmax };
                forces[2 * k] -= fa;
                forces[2 * k + 1] += fa;
            }
        }
        self.forces = forces;
    }

    /// Applies the forces of [`World::compute_forces`] over `dt` with the rods' mobility.
    fn apply_forces(&mut self, dt: f64) {
        let fmax = self.cfg.actuator.max_force_n;
        for k in 0..self.bars.len() {
            let (fa, fb) = (self.forces[2 * k] * dt, self.forces[2 * k + 1] * dt);
            self.apply_bar(k, fa, fb);
            if let ServoMode::Saturated { pushing } = self.act[k].mode {
                self.act[k].impulse_step += if pushing { fmax * dt } else { -fmax * dt };
            }
        }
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
            let lo = if law == StringLaw::TensionOnly {
                -c.elastic * h
            } else {
                f64::NEG_INFINITY
            };
            self.srows.push(StringRow {
                s: si,
                e: c.e,
                pi,
                pj,
                ch: s.damping_n_s_per_m * h,
                lo,
                lam: 0.0,
                out: false,
            });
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
                self.nrows.push(NormalRow {
                    n,
                    pa,
                    pb: None,
                    node: i,
                    hf0,
                    hb,
                    lam: 0.0,
                    out: false,
                });
                if mu_s > 0.0 || mu_d > 0.0 {
                    let vt = Vector2::new(self.v[i].x, self.v[i].y);
                    let speed = vt.norm();
                    // a contact slower than the stiction velocity sticks where it is
                    let anchor =
                        self.contact[i].anchor.or((speed < fr.stiction_velocity_m_s)
                            .then_some([self.x[i].x, self.x[i].y]));
                    // stiction spring: mu_s N at the largest stiction deformation
                    let kt = mu_s * (hf0 / h).max(1e-3) / fr.stiction_deformation_m;
                    let pa = [self.node_resp(i, V3::x()), self.node_resp(i, V3::y())];
                    let k = Matrix2::new(
                        pa[0].point_resp().x,
                        pa[1].point_resp().x,
                        pa[0].point_resp().y,
                        pa[1].point_resp().y,
                    );
                    if k.determinant().abs() < 1e-300 {
                        continue;
                    }
                    let m_eff = 2.0 / k.trace();
                    let b_stick = h * (h * kt + 2.0 * (kt * m_eff).sqrt());
                    let (stick, mu, fdir) = match anchor {
                        Some(a) => {
                            let off = Vector2::new(self.x[i].x - a[0], self.x[i].y - a[1]);
                            (Some((off * (h * kt), b_stick)), mu_s, Vector2::zeros())
                        }
                        None => (
                            None,
                            step(
                                speed,
                                fr.stiction_velocity_m_s,
                                mu_s,
                                fr.transition_velocity_m_s,
                                mu_d,
                            ),
                            -vt / speed,
                        ),
                    };
                    // optionally, a sliding contact's friction turns with its slip within the
                    // step: across the slip it acts as a damper `mu N / |v|` (implicit, like the
                    // strings' damping; the explicit direction resolves it only for
                    // h < 2 m |v| / (mu N), a fraction of a ms at the slip speeds of Table 4)
                    // (none without friction: with mu_d = 0 a fast slide has mu = 0, and a
                    // damper of zero gain would enter the block with an infinite compliance)
                    let drag = (fr.implicit_direction && stick.is_none())
                        .then(|| {
                            let across = V3::new(-vt.y, vt.x, 0.0) / speed;
                            let c = mu * (hf0 / h) / speed.max(fr.stiction_velocity_m_s);
                            (across, self.node_resp(i, across), h * c)
                        })
                        .filter(|&(_, _, b)| b > 0.0);
                    self.frows.push(FrictionRow {
                        normal: ni,
                        t1: V3::x(),
                        t2: V3::y(),
                        pa,
                        pb: None,
                        stick,
                        b_stick,
                        fdir,
                        fdir3: V3::new(fdir.x, fdir.y, 0.0),
                        drag,
                        drag_lam: 0.0,
                        anchor,
                        deformation: V3::zeros(),
                        switched: false,
                        mu,
                        lam: Vector2::zeros(),
                    });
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
                    let (pa, qa, pb, qb) = (
                        self.x[2 * ka],
                        self.x[2 * ka + 1],
                        self.x[2 * kb],
                        self.x[2 * kb + 1],
                    );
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
                        if c.norm() > 1e-12 {
                            c.normalize()
                        } else {
                            V3::z()
                        }
                    };
                    let (hf0, hb) = impact_terms(&bc, pen, h);
                    let (ra_, rb_) = (self.point_resp(ka, s, n), self.point_resp(kb, t, n));
                    let ni = self.nrows.len();
                    self.nrows.push(NormalRow {
                        n,
                        pa: ra_,
                        pb: Some(rb_),
                        node: GROUND,
                        hf0,
                        hb,
                        lam: 0.0,
                        out: false,
                    });
                    self.bar_contacts.push(BarContact {
                        bars: (ka, kb),
                        distance_m: dist,
                        normal_n: 0.0,
                        friction_n: 0.0,
                    });
                    let mu = self.cfg.friction.bar_bar_mu;
                    if mu > 0.0 {
                        let t1 = n
                            .cross(&if n.x.abs() < 0.9 { V3::x() } else { V3::y() })
                            .normalize();
                        let t2 = n.cross(&t1);
                        let pa = [self.point_resp(ka, s, t1), self.point_resp(ka, s, t2)];
                        let pb = [self.point_resp(kb, t, t1), self.point_resp(kb, t, t2)];
                        self.push_bar_friction(ni, [t1, t2], pa, pb, h);
                    }
                }
            }
        }
    }

    /// Adds the friction of a bar-bar contact (`bar_bar_mu`, static and sliding) as a ground
    /// contact's: a pair that stuck in the last substep (it has a stiction deformation, its
    /// relative tangential displacement) or slips slower than the stiction velocity sticks
    /// through the stiction spring `kt` (`mu N` at the largest stiction deformation), critically
    /// damped on the pair's relative mass; a faster one slides with Coulomb friction opposing
    /// the relative tangential velocity of A with respect to B at the start of the substep.
    fn push_bar_friction(
        &mut self,
        normal: usize,
        [t1, t2]: [V3; 2],
        pa: [PointResp; 2],
        pb: [PointResp; 2],
        h: f64,
    ) {
        let fr = self.cfg.friction;
        let mu = fr.bar_bar_mu;
        let nrow = &self.nrows[normal];
        let n = nrow.n;
        let kt = mu * (nrow.hf0 / h).max(1e-3) / fr.stiction_deformation_m;
        let deformation = self.bar_stick[pa[0].bar * self.bars.len() + pb[0].bar];
        let vrel = pa[0].vel_vec(&self.v) - pb[0].vel_vec(&self.v);
        let vt = vrel - n * vrel.dot(&n);
        // the relative velocity of the two points per unit impulse pair along t1 and t2
        let trace = (pa[0].point_resp() + pb[0].point_resp()).dot(&t1)
            + (pa[1].point_resp() + pb[1].point_resp()).dot(&t2);
        if trace <= 0.0 {
            return;
        }
        let m_eff = 2.0 / trace;
        let b_stick = h * (h * kt + 2.0 * (kt * m_eff).sqrt());
        let deformation =
            deformation.or((vt.norm() < fr.stiction_velocity_m_s).then_some(V3::zeros()));
        let (stick, fdir3, deformation) = match deformation {
            Some(e) => {
                let e = t1 * e.dot(&t1) + t2 * e.dot(&t2);
                let hke = Vector2::new(e.dot(&t1), e.dot(&t2)) * (h * kt);
                (Some((hke, b_stick)), V3::zeros(), e)
            }
            None => (None, -vt / vt.norm(), V3::zeros()),
        };
        self.frows.push(FrictionRow {
            normal,
            t1,
            t2,
            pa,
            pb: Some(pb),
            stick,
            b_stick,
            fdir: Vector2::new(fdir3.dot(&t1), fdir3.dot(&t2)),
            fdir3,
            drag: None,
            drag_lam: 0.0,
            anchor: None,
            deformation,
            switched: false,
            mu,
            lam: Vector2::zeros(),
        });
    }

    /// Collects the rows of the block: every string-damping row, every contact normal row (a
    /// sliding contact's with its Coulomb friction), both components of every sticking ground
    /// friction row.
    fn collect_block(&mut self) {
        // the rows are written into the storage of the previous block's (no row copies)
        let mut rows = core::mem::take(&mut self.brows);
        let mut len = 0;
        for (i, r) in self.srows.iter().enumerate() {
            if r.out {
                continue;
            }
            let row = BRow::next(&mut rows, &mut len, BKind::Str(i), 0.0, 1.0 / r.ch);
            row.node(r.e, r.e, r.pi);
            row.node(-r.e, -r.e, r.pj.negated());
        }
        for i in 0..self.nrows.len() {
            if !self.nrows[i].out {
                let (a, inv_k) = self.nrows[i].block_terms();
                let row = BRow::next(&mut rows, &mut len, BKind::Nor(i), a, inv_k);
                self.normal_brow(i, row);
            }
        }
        for (i, f) in self.frows.iter().enumerate() {
            if let (None, Some((dir, resp, b))) = (f.stick, f.drag)
                && !self.nrows[f.normal].out
            {
                let row = BRow::next(&mut rows, &mut len, BKind::Drag(i), 0.0, 1.0 / b);
                row.node(dir, dir, resp);
            }
        }
        for (i, f) in self.frows.iter().enumerate() {
            let Some((hke, b)) = f.stick else { continue };
            for c in 0..2 {
                let t = if c == 0 { f.t1 } else { f.t2 };
                let row = BRow::next(&mut rows, &mut len, BKind::Fric(i, c), -hke[c], 1.0 / b);
                match &f.pb {
                    // ground: at the node
                    None => row.node(t, t, f.pa[c]),
                    // bar-bar: the relative velocity of the two contact points
                    Some(pb) => {
                        row.point(f.pa[c].s, t, t, f.pa[c]);
                        row.point(pb[c].s, -t, -t, pb[c].negated());
                    }
                }
            }
        }
        rows.truncate(len);
        self.brows = rows;
    }

    /// Writes into `row` (already reset to `Nor(i)`) the ends of contact normal `nrows[i]`:
    /// measured along the normal, applied along the normal plus the Coulomb friction of a
    /// sliding contact (`n + mu f`).
    fn normal_brow(&self, i: usize, row: &mut BRow) {
        let r = &self.nrows[i];
        // the sliding friction of this contact rides on its normal impulse
        let mut g = r.n;
        if let Some(f) = self
            .frows
            .iter()
            .find(|f| f.normal == i && f.stick.is_none())
        {
            g += f.fdir3 * f.mu;
        }
        let ra = if g == r.n {
            r.pa
        } else {
            self.point_resp(r.pa.bar, r.pa.s, g)
        };
        if r.node == GROUND {
            row.point(r.pa.s, r.n, g, ra);
        } else {
            row.node(r.n, g, ra);
        }
        if let Some(pb) = &r.pb {
            let rb = if g == r.n {
                *pb
            } else {
                self.point_resp(pb.bar, pb.s, g)
            };
            row.point(pb.s, -r.n, -g, rb.negated());
        }
    }

    /// Assembles and factorizes `S = K^-1 + A` of the block rows, `A = J W G^T`. `W` is block
    /// diagonal per bar, so `A` is a sum over bars of the couplings of the row ends on each bar:
    /// `J_p^T W_nn' G_q` with `W_nn = 2/m (2 I - 1.5 u u^T)` and `W_nn' = 2/m (-I + 1.5 u u^T)`
    /// for the two nodes of a held bar (no `u u^T` terms for a back-driven one).
    ///
    /// `G` differs from `J` only in the normal rows of sliding contacts (`G = n + mu f`), so
    /// `S = S0 + Y E^T` with the symmetric positive definite `S0 = K^-1 + J W J^T`, `E` selecting
    /// those `m` rows and `Y = J W (mu f)^T` their friction couplings. `S0` is factorized by
    /// Cholesky (lower triangle only), and the sliding part is solved exactly by the
    /// Sherman-Morrison-Woodbury identity, `S^-1 = S0^-1 - S0^-1 Y C^-1 E^T S0^-1` with the
    /// small `C = I + E^T S0^-1 Y = I + P^T Q`, `P = L^-1 E`, `Q = L^-1 Y` (forward solves only;
    /// `P` is cheap, the sliding normal rows coming after the strings).
    ///
    /// `reuse`: the factor in `bmat` is of an earlier active-set pass of this substep. `S0`'s
    /// row of a block row depends only on that row and the bars (unchanged within a substep),
    /// and row `p` of the Cholesky factor only on rows `0..=p` of `S0`, so the rows before the
    /// first one that differs from that factor's rows are kept (the same bits as a
    /// refactorization: the rows that change in a pass are usually the trailing contact rows).
    fn factor_block(&mut self, reuse: bool) {
        let n = self.brows.len();
        let mut keep = if reuse {
            self.fkinds
                .iter()
                .zip(&self.brows)
                .take_while(|(k, r)| **k == r.kind)
                .count()
        } else {
            0
        };
        if n > self.bstride {
            self.bstride = n;
            self.bmat.resize(n * n, 0.0);
            keep = 0;
        }
        let ld = self.bstride;
        self.fkinds.clear();
        self.fkinds.extend(self.brows.iter().map(|r| r.kind));
        // only the lower triangle is ever read (assembly, factor, solves): zero just that
        for p in keep..n {
            self.bmat[p * ld..=p * ld + p].fill(0.0);
        }
        for e in &mut self.bar_ends {
            e.clear();
        }
        for e in &mut self.slide_ends {
            e.clear();
        }
        self.ycols.clear();
        for (p, r) in self.brows.iter().enumerate() {
            let sliding = r.ends[..r.nends].iter().any(|(_, j, g)| j != g);
            let col = if sliding {
                self.ycols.push(p);
                self.ycols.len() - 1
            } else {
                usize::MAX
            };
            for &(node, j, g) in &r.ends[..r.nends] {
                let k = node / 2;
                let u = self.u[k];
                let d = g - j;
                let e = BarEnd {
                    row: p,
                    node,
                    j,
                    ju: j.dot(&u),
                    col,
                    d,
                    du: d.dot(&u),
                };
                self.bar_ends[k].push(e);
                if sliding {
                    self.slide_ends[k].push(e);
                }
            }
        }
        let m = self.ycols.len();
        self.ymat.clear();
        self.ymat.resize(m * n, 0.0);
        for k in 0..self.bars.len() {
            let im = self.im[k];
            if im == 0.0 {
                continue;
            }
            let lk = if self.locked[k] { 1.5 } else { 0.0 };
            let ends = &self.bar_ends[k];
            for ea in ends {
                // `im (alpha ja.jb + beta ua ub)` with `alpha ja` and `beta ua` taken per end:
                // alpha is 2 or -1, so `(alpha ja).jb` is `alpha (ja.jb)` to the bit
                let same = (ea.j * 2.0, -lk * ea.ju);
                let other = (-ea.j, lk * ea.ju);
                // lower triangle of S0 (the rows of the kept factor excepted): the ends are in
                // row order
                if ea.row >= keep {
                    let row = &mut self.bmat[ea.row * ld..ea.row * ld + ea.row + 1];
                    for eb in ends.iter().take_while(|e| e.row <= ea.row) {
                        let (ja, bu) = if ea.node == eb.node { same } else { other };
                        row[eb.row] += im * (ja.dot(&eb.j) + bu * eb.ju);
                    }
                }
                for eb in &self.slide_ends[k] {
                    let (ja, bu) = if ea.node == eb.node { same } else { other };
                    self.ymat[eb.col * n + ea.row] += im * (ja.dot(&eb.d) + bu * eb.du);
                }
            }
        }
        for (p, r) in self.brows.iter().enumerate().skip(keep) {
            self.bmat[p * ld + p] += r.inv_k;
        }
        cholesky_in_place(&mut self.bmat, n, ld, keep, &mut self.bdinv);
        // Q = L^-1 Y and P = L^-1 E (e_q's forward solve starts at row q)
        self.pmat.clear();
        self.pmat.resize(m * n, 0.0);
        for (c, &q) in self.ycols.iter().enumerate() {
            self.pmat[c * n + q] = 1.0;
        }
        forward_solve_yp(
            &self.bmat,
            &self.bdinv,
            n,
            ld,
            &mut self.ymat,
            &mut self.pmat,
            &self.ycols,
        );
        self.factor_capacitance();
    }

    /// LU factors of the Woodbury capacitance matrix `C = I + E^T S0^-1 Y = I + P^T Q` of the
    /// sliding rows.
    fn factor_capacitance(&mut self) {
        let (n, m) = (self.brows.len(), self.ycols.len());
        self.cmat.clear();
        self.cmat.resize(m * m, 0.0);
        for a in 0..m {
            let pa = &self.pmat[a * n..(a + 1) * n];
            let q = self.ycols[a];
            for b in 0..m {
                let qb = &self.ymat[b * n..(b + 1) * n];
                self.cmat[a * m + b] = f64::from(u8::from(a == b)) + dot(&pa[q..], &qb[q..]);
            }
        }
        lu_in_place(&mut self.cmat, m, &mut self.cperm);
    }

    fn block_lam(&self, kind: BKind) -> f64 {
        match kind {
            BKind::Str(i) => self.srows[i].lam,
            BKind::Nor(i) => self.nrows[i].lam,
            BKind::Fric(i, c) => self.frows[i].lam[c],
            BKind::Drag(i) => self.frows[i].drag_lam,
        }
    }

    fn set_block_lam(&mut self, kind: BKind, lam: f64) {
        match kind {
            BKind::Str(i) => self.srows[i].lam = lam,
            BKind::Nor(i) => self.nrows[i].lam = lam,
            BKind::Fric(i, c) => self.frows[i].lam[c] = lam,
            BKind::Drag(i) => self.frows[i].drag_lam = lam,
        }
    }

    /// Exact update of all block rows for the current velocities:
    /// `(K^-1 + A) d = K^-1 (a - lam) - J v`, `lam += d`.
    fn solve_block(&mut self) {
        let n = self.brows.len();
        if n == 0 {
            return;
        }
        let mut bres = core::mem::take(&mut self.bres);
        bres.clear();
        bres.extend(
            self.brows
                .iter()
                .map(|r| r.inv_k * (r.a - self.block_lam(r.kind)) - r.jv(&self.v)),
        );
        self.bres = bres;
        let ld = self.bstride;
        forward_solve(&self.bmat, &self.bdinv, n, ld, &mut self.bres, 0);
        let m = self.ycols.len();
        if m > 0 {
            // Woodbury: y -= Q C^-1 P^T y
            self.bsmall.clear();
            for (c, &q) in self.ycols.iter().enumerate() {
                let pc = &self.pmat[c * n..(c + 1) * n];
                self.bsmall.push(dot(&pc[q..], &self.bres[q..]));
            }
            lu_solve(
                &self.cmat,
                m,
                &self.cperm,
                &mut self.bsmall,
                &mut self.bscratch,
            );
            for (c, w) in self.bsmall.iter().enumerate() {
                for (d, z) in self.bres.iter_mut().zip(&self.ymat[c * n..(c + 1) * n]) {
                    *d -= z * w;
                }
            }
        }
        backward_solve(&self.bmat, &self.bdinv, n, ld, &mut self.bres);
        for p in 0..n {
            let (kind, d) = (self.brows[p].kind, self.bres[p]);
            self.brows[p].apply(&mut self.v, d);
            let lam = self.block_lam(kind) + d;
            self.set_block_lam(kind, lam);
        }
    }

    /// Enforces the bounds of the block rows that the unconstrained solve violated: a
    /// separating contact (negative normal impulse) and a slack cable (tension below zero)
    /// leave the block with their bound impulse; a sticking contact whose friction exceeds
    /// `mu_s N` breaks away and slides (its Coulomb impulse then rides on its normal row).
    /// Returns whether the block changed (the caller re-collects and refactors it).
    fn enforce_block_bounds(&mut self) -> bool {
        let mut changed = false;
        let mut p = 0;
        while p < self.brows.len() {
            let kind = self.brows[p].kind;
            let remove = match kind {
                BKind::Str(i) => {
                    let row = &self.srows[i];
                    (row.lam < row.lo).then_some(row.lo - row.lam)
                }
                BKind::Nor(i) => (self.nrows[i].lam < 0.0).then_some(-self.nrows[i].lam),
                BKind::Fric(i, _) => {
                    let f = &self.frows[i];
                    let bound = f.mu * self.nrows[f.normal].lam.max(0.0);
                    (f.lam.norm() > bound).then_some(0.0)
                }
                // the damper across the slip leaves with its contact's normal row
                BKind::Drag(i) => {
                    let f = &self.frows[i];
                    self.nrows[f.normal].out.then_some(-f.drag_lam)
                }
            };
            match remove {
                Some(fix) => {
                    if let BKind::Fric(i, _) = kind {
                        // break away: the pair leaves the block and the contact slides at
                        // mu_s (its speed is below the stiction velocity), the friction
                        // impulse keeping the direction the stiction spring pulled in
                        let f = &mut self.frows[i];
                        f.stick = None;
                        f.anchor = None;
                        f.switched = true;
                        f.fdir = if f.lam.norm() > 0.0 {
                            f.lam / f.lam.norm()
                        } else {
                            Vector2::zeros()
                        };
                        // from here on the Coulomb impulse rides on the normal row (the block
                        // is re-collected), is reported and counted in the actuator forces
                        f.fdir3 = f.t1 * f.fdir.x + f.t2 * f.fdir.y;
                        // take the stick impulse back: the Coulomb impulse replaces it
                        let lam = f.lam;
                        f.lam = Vector2::zeros();
                        let coulomb = f.fdir * (f.mu * self.nrows[f.normal].lam.max(0.0));
                        let (p0, p1) = (f.pa[0], f.pa[1]);
                        p0.apply(&mut self.v, coulomb.x - lam.x);
                        p1.apply(&mut self.v, coulomb.y - lam.y);
                        if let Some([q0, q1]) = f.pb {
                            q0.apply(&mut self.v, lam.x - coulomb.x);
                            q1.apply(&mut self.v, lam.y - coulomb.y);
                        }
                        self.brows
                            .retain(|b| !matches!(b.kind, BKind::Fric(j, _) if j == i));
                    } else {
                        self.brows[p].apply(&mut self.v, fix);
                        let lam = self.block_lam(kind) + fix;
                        self.set_block_lam(kind, lam);
                        match kind {
                            BKind::Str(i) => self.srows[i].out = true,
                            BKind::Nor(i) => self.nrows[i].out = true,
                            BKind::Fric(..) | BKind::Drag(_) => {}
                        }
                        self.brows.remove(p);
                    }
                    changed = true;
                }
                None => p += 1,
            }
        }
        changed
    }

    /// The implicit velocity solve, exact for the current active set: one direct solve of all
    /// rows (string damping, contact normals with the Coulomb friction of sliding contacts,
    /// sticking friction), then active-set passes (separation, slack, break-away, a slip that
    /// friction would reverse) with a refactorization each, at most `solver_iterations`. No row
    /// is privileged by its order, so mirror-symmetric motions stay symmetric.
    fn solve_rows(&mut self) {
        self.collect_block();
        self.factor_block(false);
        let nf = self.frows.len();
        self.solve_block();
        let mut guard = 0;
        loop {
            let mut changed = self.enforce_block_bounds();
            // a sliding contact whose slip the friction reversed comes to rest and sticks (a
            // ground contact at its static coefficient). All are decided on the same velocities
            // before any impulse is taken back (no row order matters, so mirror-symmetric
            // contacts decide alike)
            let mut reversed = core::mem::take(&mut self.reversed);
            reversed.clear();
            reversed.extend((0..nf).filter(|&r| {
                let f = &self.frows[r];
                if f.stick.is_some() || f.switched || f.fdir3 == V3::zeros() {
                    return false;
                }
                let nrow = &self.nrows[f.normal];
                let lam_n = nrow.impulse();
                let vrel = match &f.pb {
                    None => f.pa[0].vel_vec(&self.v),
                    Some(pb) => f.pa[0].vel_vec(&self.v) - pb[0].vel_vec(&self.v),
                };
                lam_n > 0.0 && vrel.dot(&f.fdir3) > 0.0
            }));
            for &r in &reversed {
                let f = self.frows[r];
                let nrow = &self.nrows[f.normal];
                let lam_n = nrow.impulse();
                let node = nrow.node;
                // take the Coulomb impulse back
                let fr = f.fdir3 * (f.mu * lam_n);
                self.point_resp(f.pa[0].bar, f.pa[0].s, fr)
                    .apply(&mut self.v, -1.0);
                if let Some(pb) = &f.pb {
                    self.point_resp(pb[0].bar, pb[0].s, fr)
                        .apply(&mut self.v, 1.0);
                }
                if let Some((_, resp, _)) = f.drag {
                    resp.apply(&mut self.v, -f.drag_lam);
                }
                let row = &mut self.frows[r];
                row.switched = true;
                row.drag_lam = 0.0;
                // sticks from here, with no stiction deformation yet
                row.stick = Some((Vector2::zeros(), row.b_stick));
                row.deformation = V3::zeros();
                if row.pb.is_none() {
                    row.anchor = Some([self.x[node].x, self.x[node].y]);
                    row.mu = self.cfg.static_mu;
                }
                changed = true;
            }
            self.reversed = reversed;
            if !changed || guard >= self.cfg.solver_iterations {
                break;
            }
            self.collect_block();
            self.factor_block(true);
            self.solve_block();
            guard += 1;
        }
        // Coulomb impulses of the sliding contacts
        for i in 0..nf {
            let f = self.frows[i];
            if f.stick.is_none() {
                let nrow = self.nrows[f.normal];
                let lam_n = nrow.impulse();
                let mut fr = f.fdir3 * (f.mu * lam_n);
                if let Some((across, _, _)) = f.drag {
                    fr += across * f.drag_lam;
                }
                self.frows[i].lam = Vector2::new(fr.dot(&f.t1), fr.dot(&f.t2));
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
                let rate = if (target <= lmin && self.act[k].rate_m_s < 0.0)
                    || (target >= lmax && self.act[k].rate_m_s > 0.0)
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
                self.u[k] = un;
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
                    self.locked[k] = true;
                    self.act[k].fault = Some(ErrorKind::EndStop);
                    self.act[k].rate_m_s = 0.0;
                }
                self.act[k].length_m = clamped;
                let d = self.x[b] - self.x[a];
                self.u[k] = d / d.norm();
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
                    let held =
                        (at_min && f > 0.0) || (at_max && f < 0.0) || a.braked || a.fault.is_some();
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
            a.saturated_in_period |= matches!(a.mode, ServoMode::Saturated { .. });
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

    /// The stiction deformation of each sticking bar-bar contact after the solve: the last one
    /// (in the contact's tangent plane) plus this substep's relative tangential displacement,
    /// `e + h v` as the stick row's implicit spring has it. Pairs that slide or part (their
    /// normal row left the block) have none.
    fn update_bar_stick(&mut self, h: f64) {
        self.bar_stick.fill(None);
        let nb = self.bars.len();
        for f in &self.frows {
            let (Some(pb), Some(_)) = (&f.pb, f.stick) else {
                continue;
            };
            // a pair that is parting keeps no deformation
            if self.nrows[f.normal].out {
                continue;
            }
            let vrel = f.pa[0].vel_vec(&self.v) - pb[0].vel_vec(&self.v);
            let vt = f.t1 * vrel.dot(&f.t1) + f.t2 * vrel.dot(&f.t2);
            self.bar_stick[f.pa[0].bar * nb + pb[0].bar] = Some(f.deformation + vt * h);
        }
    }

    fn update_friction_states(&mut self) {
        for c in &mut self.contact {
            c.anchor = None;
        }
        for f in &self.frows {
            if f.pb.is_none() {
                let node = self.nrows[f.normal].node;
                self.contact[node].anchor = if f.stick.is_some() { f.anchor } else { None };
            }
        }
    }
}

/// In-place Cholesky `S = L L^T` of the dense symmetric positive-definite `n x n` matrix `a`
/// (row-major with row stride `ld`, only the lower triangle is read); the lower triangle
/// receives `L` and `dinv` the reciprocals of its diagonal. The first `keep` rows (and
/// `dinv[..keep]`) already hold their factor and are left alone: entry `(i, j)` of `L` depends
/// only on rows `i` and `j`, so the rest is computed to the same bits as a full factorization. A
/// non-positive pivot (impossible for `S`, kept as a guard) is replaced by a tiny positive one.
fn cholesky_in_place(a: &mut [f64], n: usize, ld: usize, keep: usize, dinv: &mut Vec<f64>) {
    dinv.truncate(keep);
    for j in 0..n {
        let (_, rest) = a.split_at_mut(j * ld);
        let (row_j, below) = rest.split_at_mut(ld);
        let inv = if j < keep {
            dinv[j]
        } else {
            let d = row_j[j] - dot(&row_j[..j], &row_j[..j]);
            let d = if d > 0.0 { d.sqrt() } else { 1e-150 };
            row_j[j] = d;
            let inv = 1.0 / d;
            dinv.push(inv);
            inv
        };
        let skip = keep.saturating_sub(j + 1);
        for row_i in below.chunks_exact_mut(ld).take(n - j - 1).skip(skip) {
            row_i[j] = (row_i[j] - dot(&row_i[..j], &row_j[..j])) * inv;
        }
    }
}

/// Dot product of two equally long slices, in four interleaved partial sums (so that it
/// vectorizes; the summation order is fixed, the result deterministic).
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for i in 0..4 {
            acc[i] += x[i] * y[i];
        }
    }
    let mut s = (acc[0] + acc[2]) + (acc[1] + acc[3]);
    for (x, y) in ra.iter().zip(rb) {
        s += x * y;
    }
    s
}

/// Solves `L y = b` in place with the factor of [`cholesky_in_place`] (`dinv`: the reciprocals
/// of its diagonal; a multiplication instead of a division keeps the serial dependency chain
/// of the substitution short), `b` being zero above row `from`.
fn forward_solve(l: &[f64], dinv: &[f64], n: usize, ld: usize, b: &mut [f64], from: usize) {
    for (i, row) in l[..n * ld].chunks_exact(ld).enumerate().skip(from) {
        b[i] = (b[i] - dot(&row[from..i], &b[from..i])) * dinv[i];
    }
}

/// The `2 m` forward solves of [`forward_solve`] for the Woodbury columns, `Q = L^-1 Y` (from
/// row 0) and `P = L^-1 E` (column `c` from row `qs[c]`), `n` per column, interleaved by rows:
/// each substitution is a serial chain, and independent chains overlap. Every column gets the
/// same operations in the same order as alone.
fn forward_solve_yp(
    l: &[f64],
    dinv: &[f64],
    n: usize,
    ld: usize,
    y: &mut [f64],
    p: &mut [f64],
    qs: &[usize],
) {
    for (i, row) in l[..n * ld].chunks_exact(ld).enumerate() {
        for col in y.chunks_exact_mut(n) {
            col[i] = (col[i] - dot(&row[..i], &col[..i])) * dinv[i];
        }
        for (col, &q) in p.chunks_exact_mut(n).zip(qs) {
            if i >= q {
                col[i] = (col[i] - dot(&row[q..i], &col[q..i])) * dinv[i];
            }
        }
    }
}

/// Solves `L^T x = y` in place with the factor of [`cholesky_in_place`] (column-oriented, so
/// that `L` is read by rows).
fn backward_solve(l: &[f64], dinv: &[f64], n: usize, ld: usize, b: &mut [f64]) {
    for (i, row) in l[..n * ld].chunks_exact(ld).enumerate().rev() {
        let xi = b[i] * dinv[i];
        b[i] = xi;
        for (bk, lik) in b[..i].iter_mut().zip(&row[..i]) {
            *bk -= lik * xi;
        }
    }
}

/// In-place LU factorization with partial pivoting of the dense row-major `n x n` matrix `a`:
/// `P a = L U`, unit-lower `L` below the diagonal, `U` on and above it, row `i` of `P a` being
/// row `perm[i]` of `a`. A zero pivot (impossible for the block matrix, kept as a guard) is
/// replaced by a tiny one.
fn lu_in_place(a: &mut [f64], n: usize, perm: &mut Vec<usize>) {
    perm.clear();
    perm.extend(0..n);
    for j in 0..n {
        // pivot: largest magnitude in column j at or below the diagonal (first on ties)
        let mut piv = j;
        let mut best = a[j * n + j].abs();
        for i in (j + 1)..n {
            let v = a[i * n + j].abs();
            if v > best {
                best = v;
                piv = i;
            }
        }
        if piv != j {
            for c in 0..n {
                a.swap(j * n + c, piv * n + c);
            }
            perm.swap(j, piv);
        }
        if a[j * n + j] == 0.0 {
            a[j * n + j] = 1e-300;
        }
        let inv = 1.0 / a[j * n + j];
        let (top, below) = a.split_at_mut((j + 1) * n);
        let row_j = &top[j * n..];
        for row_i in below.chunks_exact_mut(n) {
            let f = row_i[j] * inv;
            row_i[j] = f;
            if f != 0.0 {
                for (x, y) in row_i[j + 1..].iter_mut().zip(&row_j[j + 1..]) {
                    *x -= f * y;
                }
            }
        }
    }
}

/// Solves `a x = b` in place with the factors of [`lu_in_place`].
fn lu_solve(lu: &[f64], n: usize, perm: &[usize], b: &mut [f64], scratch: &mut Vec<f64>) {
    scratch.clear();
    scratch.extend(perm.iter().map(|&p| b[p]));
    b.copy_from_slice(scratch);
    for (i, row) in lu.chunks_exact(n).enumerate() {
        let s: f64 = row[..i]
            .iter()
            .zip(&b[..i])
            .fold(0.0, |s, (l, x)| s + l * x);
        b[i] -= s;
    }
    for (i, row) in lu.chunks_exact(n).enumerate().rev() {
        let s: f64 = row[i + 1..]
            .iter()
            .zip(&b[i + 1..])
            .fold(0.0, |s, (u, x)| s + u * x);
        b[i] = (b[i] - s) / row[i];
    }
}

/// `h F(d)` and `h (c(d) + h dF/dd)` of the IMPACT law at penetration `d`: the elastic force is
/// linearised about `d` so that the contact is integrated implicitly.
fn impact_terms(p: &ContactParams, d: f64, h: f64) -> (f64, f64) {
    // d^(e-1), with the common Hertz exponent 1.5 as a square root
    let pe1 = if p.exponent == 1.5 {
        d.sqrt()
    } else {
        d.powf(p.exponent - 1.0)
    };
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
    let mut s = if denom > 1e-14 * a * e {
        ((b * f - c * e) / denom).clamp(0.0, 1.0)
    } else {
        0.0
    };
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

    /// Deterministic pseudo-random numbers in [-0.5, 0.5).
    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (*seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }

    /// Lower triangle of `B B^T + n I` (row-major, row stride `ld`), symmetric positive definite.
    fn spd(b: &[f64], n: usize, ld: usize) -> Vec<f64> {
        let mut a = vec![0.0; ld * ld];
        for i in 0..n {
            for j in 0..=i {
                let s: f64 = (0..n).map(|k| b[i * n + k] * b[j * n + k]).sum();
                a[i * ld + j] = s + if i == j { n as f64 } else { 0.0 };
            }
        }
        a
    }

    #[test]
    fn cholesky_keeping_leading_rows_is_bit_identical_to_a_full_factorization() {
        let (n, ld, keep) = (11, 13, 7);
        let mut seed = 7;
        let b0: Vec<f64> = (0..n * n).map(|_| lcg(&mut seed)).collect();
        let mut factor = spd(&b0, n, ld);
        let mut dinv = Vec::new();
        cholesky_in_place(&mut factor, n, ld, 0, &mut dinv);
        // the rows from `keep` on change (rows before it stay those of the first matrix)
        let mut b1 = b0.clone();
        b1[keep * n..].iter_mut().for_each(|x| *x = lcg(&mut seed));
        let a1 = spd(&b1, n, ld);
        let mut full = a1.clone();
        let mut full_dinv = Vec::new();
        cholesky_in_place(&mut full, n, ld, 0, &mut full_dinv);
        for i in keep..n {
            factor[i * ld..=i * ld + i].copy_from_slice(&a1[i * ld..=i * ld + i]);
        }
        cholesky_in_place(&mut factor, n, ld, keep, &mut dinv);
        for i in 0..n {
            for j in 0..=i {
                assert_eq!(
                    factor[i * ld + j].to_bits(),
                    full[i * ld + j].to_bits(),
                    "L[{i}][{j}]"
                );
            }
        }
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&dinv), bits(&full_dinv));
        // and it is a factor: L L^T reproduces the matrix
        for i in 0..n {
            for j in 0..=i {
                let s: f64 = (0..=j).map(|k| full[i * ld + k] * full[j * ld + k]).sum();
                assert!((s - a1[i * ld + j]).abs() < 1e-12, "({i}, {j})");
            }
        }
    }

    #[test]
    fn woodbury_columns_solved_together_match_single_solves_bit_for_bit() {
        let (n, ld) = (9, 9);
        let mut seed = 11;
        let b: Vec<f64> = (0..n * n).map(|_| lcg(&mut seed)).collect();
        let mut l = spd(&b, n, ld);
        let mut dinv = Vec::new();
        cholesky_in_place(&mut l, n, ld, 0, &mut dinv);
        let qs = [3, 6];
        let y0: Vec<f64> = (0..qs.len() * n).map(|_| lcg(&mut seed)).collect();
        let mut p0 = vec![0.0; qs.len() * n];
        for (c, &q) in qs.iter().enumerate() {
            p0[c * n + q] = 1.0;
        }
        let (mut y, mut p) = (y0.clone(), p0.clone());
        forward_solve_yp(&l, &dinv, n, ld, &mut y, &mut p, &qs);
        for (c, &q) in qs.iter().enumerate() {
            let mut yc = y0[c * n..(c + 1) * n].to_vec();
            forward_solve(&l, &dinv, n, ld, &mut yc, 0);
            let mut pc = p0[c * n..(c + 1) * n].to_vec();
            forward_solve(&l, &dinv, n, ld, &mut pc, q);
            for i in 0..n {
                assert_eq!(y[c * n + i].to_bits(), yc[i].to_bits(), "Q[{i}][{c}]");
                assert_eq!(p[c * n + i].to_bits(), pc[i].to_bits(), "P[{i}][{c}]");
            }
        }
    }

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
