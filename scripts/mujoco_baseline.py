#!/usr/bin/env python3
"""MuJoCo baseline: the six-bar robot in a general-purpose engine, for a speed comparison.

Not part of the build or CI; a one-off measuring aid (the figures and the commands that made them
are in docs/benchmarks.md, "A general-purpose engine on the same model"). Dependencies (any Linux, Python >= 3.9):

    python3 -m venv /tmp/mujoco-baseline/venv
    /tmp/mujoco-baseline/venv/bin/pip install mujoco numpy

Usage:

    target/release/sixbar simulate --duration 60 --out run.csv
    /tmp/mujoco-baseline/venv/bin/python scripts/mujoco_baseline.py --csv run.csv

Model: 12 nodes, 6 bars, each two 75 g capsule halves (a free body and a child on a slide
joint along the bar) whose masses together give the rod's `m l^2 / 12` at 0.18 m; 24 spatial
tendons (5000 N/m, 80 N s/m, rest length 0.132907 m, both directions like the plant's default
`bidirectional` law); plane z = 0, gravity 9.81, MuJoCo's soft contacts with one friction
coefficient (`--mu`, default 0.9 = Table 3's static value; bar-bar 0.3). The initial pose is
the plant's settled pose (CSV row t = 0); the bars replay the plant's measured lengths
(`len_L1..6`, 10 ms rows, linearly interpolated to the 1 ms control period, each period aiming
at the length of its end). Servo `equality` (default): a joint equality `q = c(t)` whose
constant is rewritten each period (MuJoCo's constraint solver holds it, no force limit);
`position`: a position actuator (kp, kv, force range +-400 N).

Timing: wall time of the `mj_step` loop only (one call per 1 ms period with `nstep` substeps,
plus one numpy write of the setpoints), after 0.5 s of untimed settling; single thread.
MuJoCo appends its warnings (e.g. the Euler runs that blow up) to MUJOCO_LOG.TXT in the
current directory; run it from a scratch directory or delete that file afterwards.
"""
import argparse
import statistics
import time

import mujoco
import numpy as np

BARS = [(2 * k, 2 * k + 1) for k in range(6)]
# crates/sixbar-model/src/robot.rs, CORRECTED_STRINGS (0-based)
STRINGS = [(4, 2), (4, 0), (4, 10), (5, 9), (5, 8), (6, 11), (2, 9), (8, 7), (0, 10), (1, 6),
           (6, 3), (7, 1), (3, 7), (8, 1), (1, 10), (5, 0), (8, 0), (9, 7), (5, 2), (11, 3),
           (4, 11), (11, 2), (6, 10), (9, 3)]
MASS, RADIUS, L_MIN, L_MAX = 0.150, 0.010, 0.18, 0.26
K, C, REST = 5000.0, 80.0, 0.134907 - 10.0 / 5000.0
HALF = L_MAX / 2  # each half's capsule runs this far from its node (halves meet at 0.26 m)


def load_csv(path):
    data = np.genfromtxt(path, delimiter=",", names=True)
    t = data["t"]
    nodes = np.array([[data[f"n{i + 1}_{a}"][0] for a in "xyz"] for i in range(12)])
    lens = np.stack([data[f"len_L{k + 1}"] for k in range(6)], axis=1)
    return t, nodes, lens


def build_xml(nodes, dt, integrator, solver, mu, servo, kp, kv, solref=2e-3, stiff=True):
    # MuJoCo's default contact (solref 0.02 s, solimp 0.9-0.95) lets 100 N push 50 g bodies
    # ~cm into each other (Table 4 then blows up); 2 ms (MuJoCo's floor is 2 dt) and d = 0.99
    # give ~0.1 mm at 100 N like the plant's IMPACT; the same for the servo and the end stops
    stiffc = f'solref="{solref} 1" solimp="0.99 0.99 0.001"'
    contact = stiffc if stiff else ""
    stops = stiffc.replace("solref", "solreflimit").replace("solimp", "solimplimit")
    half_m = MASS / 2
    # two 75 g halves with their centres at l/4 from the ends and the inertia of a rod of
    # length l/2 each: exactly m l^2 / 12 about the bar centre at l = 0.18 m
    ic, it = L_MIN / 4, half_m * (L_MIN / 2) ** 2 / 12
    ia = 0.5 * half_m * RADIUS**2
    bodies, acts, eqs = [], [], []
    for k, (a, b) in enumerate(BARS):
        pa, pb = nodes[a], nodes[b]
        u = pb - pa
        l0 = np.linalg.norm(u)
        u /= l0
        inert = f'mass="{half_m}" diaginertia="{it} {it} {ia}"'
        bodies.append(f"""
    <body name="b{k}a" pos="{pa[0]} {pa[1]} {pa[2]}" zaxis="{u[0]} {u[1]} {u[2]}">
      <freejoint/>
      <inertial pos="0 0 {ic}" {inert}/>
      <geom type="capsule" fromto="0 0 0 0 0 {HALF}" size="{RADIUS}"/>
      <site name="n{a}" pos="0 0 0"/>
      <body name="b{k}b" pos="0 0 {l0}">
        <joint name="j{k}" type="slide" axis="0 0 1" range="{L_MIN - l0} {L_MAX - l0}"/>
        <inertial pos="0 0 {-ic}" {inert}/>
        <geom type="capsule" fromto="0 0 0 0 0 {-HALF}" size="{RADIUS}"/>
        <site name="n{b}" pos="0 0 0"/>
      </body>
    </body>""")
        if servo == "position":
            acts.append(f'<position joint="j{k}" kp="{kp}" kv="{kv}" '
                        f'forcerange="-400 400" ctrlrange="{L_MIN - l0} {L_MAX - l0}"/>')
        else:
            eqs.append(f'<joint joint1="j{k}" polycoef="0 0 0 0 0" {stiffc}/>')
    tendons = "\n".join(
        f'<spatial stiffness="{K}" damping="{C}" springlength="{REST}" width="0.002">'
        f'<site site="n{i}"/><site site="n{j}"/></spatial>' for i, j in STRINGS)
    return f"""<mujoco model="sixbar">
  <option timestep="{dt}" gravity="0 0 -9.81" integrator="{integrator}" solver="{solver}"/>
  <default><geom friction="0.3 0.005 0.0001" condim="3" {contact}/><joint {stops}/></default>
  <worldbody>
    <geom name="ground" type="plane" size="5 5 0.1" friction="{mu} 0.005 0.0001"/>
    {''.join(bodies)}
  </worldbody>
  <tendon>{tendons}</tendon>
  <actuator>{''.join(acts)}</actuator>
  <equality>{''.join(eqs)}</equality>
</mujoco>"""


def run(args, dt, integrator, solver):
    t, nodes, lens = load_csv(args.csv)
    m = mujoco.MjModel.from_xml_string(
        build_xml(nodes, dt, integrator, solver, args.mu, args.servo, args.kp, args.kv,
                  args.solref, not args.default_contacts))
    d = mujoco.MjData(m)
    l0 = np.linalg.norm(nodes[1::2] - nodes[0::2], axis=1)
    nsub = max(1, round(1e-3 / dt))
    periods = int(round(args.duration * 1e3))
    tp = np.arange(1, periods + 1) * 1e-3  # each period aims at the length of its end
    target = np.stack([np.interp(tp, t, lens[:, k]) for k in range(6)], axis=1) - l0
    sink = d.ctrl if args.servo == "position" else m.eq_data[:, 0]

    def com():
        mujoco.mj_forward(m, d)
        return d.subtree_com[0].copy()

    sink[:] = lens[0] - l0
    mujoco.mj_step(m, d, nstep=int(round(0.5 / dt)))  # untimed settling, lengths held
    c0 = com()
    err = vmax = 0.0
    qa = m.jnt_qposadr[1::2]  # slide joints (bar length - l0)
    va = (m.jnt_dofadr[0::2][:, None] + np.arange(3)).ravel()  # node a linear velocities
    wall = time.perf_counter()
    for p in range(periods):
        sink[:] = target[p]
        mujoco.mj_step(m, d, nstep=nsub)
        if p % 100 == 99:  # cheap check every 0.1 s (in the timed loop, well under 1 %)
            err = max(err, float(np.max(np.abs(d.qpos[qa] - target[p]))))
            vmax = max(vmax, float(np.max(np.abs(d.qvel[va]))))
    wall = time.perf_counter() - wall
    c1 = com()
    # stable: finite, no node faster than 2 m/s at the 0.1 s samples (the gait's are ~0.1 m/s),
    # COM between 2 and 30 cm high, no bar more than 5 mm off its setpoint, no MuJoCo warning
    ok = bool(np.all(np.isfinite(d.qpos)) and vmax < 2 and 0.02 < c1[2] < 0.3 and err < 5e-3
              and d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number == 0)
    disp = c1[:2] - c0[:2]
    return dict(rtf=args.duration / wall, wall=wall, ok=ok, disp=float(np.hypot(*disp)),
                dir=float(np.degrees(np.arctan2(disp[1], disp[0]))), err=err, vmax=vmax,
                ncon=d.ncon, zc=float(c1[2]))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--csv", required=True, help="sixbar simulate --out CSV (10 ms rows)")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--dt", type=float, nargs="+", default=[1e-3, 5e-4, 2.5e-4, 1.25e-4])
    ap.add_argument("--config", nargs="+", default=["Euler/Newton", "implicitfast/Newton",
                                                     "implicitfast/PGS"],
                    help="integrator/solver pairs")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--mu", type=float, default=0.9)
    ap.add_argument("--servo", choices=["equality", "position"], default="equality")
    ap.add_argument("--solref", type=float, default=2e-3,
                    help="time constant (s) of contacts and the servo equality")
    ap.add_argument("--default-contacts", action="store_true",
                    help="MuJoCo's default soft contacts (solref 0.02 s) instead")
    ap.add_argument("--kp", type=float, default=2e4, help="position servo gain (N/m)")
    ap.add_argument("--kv", type=float, default=200.0, help="position servo damping (N s/m)")
    args = ap.parse_args()
    print(f"MuJoCo {mujoco.__version__}, servo {args.servo}, mu {args.mu}, {args.duration} s")
    print(f"{'config':22} {'dt ms':>6} {'RTF median':>10} {'min-max':>15} {'stable':>6} "
          f"{'disp m':>7} {'dir deg':>7} {'len err mm':>10}")
    for cfg in args.config:
        integ, solver = cfg.split("/")
        for dt in args.dt:
            rs = [run(args, dt, integ, solver) for _ in range(args.runs)]
            r = [x["rtf"] for x in rs]
            x = rs[0]
            print(f"{cfg:22} {dt * 1e3:6.3f} {statistics.median(r):10.1f} "
                  f"{min(r):7.1f}-{max(r):<7.1f} {str(all(y['ok'] for y in rs)):>6} "
                  f"{x['disp']:7.3f} {x['dir']:7.1f} {x['err'] * 1e3:10.3f}", flush=True)


if __name__ == "__main__":
    main()
