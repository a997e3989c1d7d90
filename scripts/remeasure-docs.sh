#!/usr/bin/env bash
# Re-runs the plant measurements behind the figures in docs/ and prints them in the docs' own
# form, so that a change of the plant (or of its defaults) can be re-measured in one go and the
# docs updated from one place. Not part of CI (about 15 minutes in release on 2 cores).
#
#   scripts/remeasure-docs.sh [OUT_DIR]            # default target/remeasure
#   PLANT_ARGS='--dt 1e-3' scripts/remeasure-docs.sh target/remeasure-1ms
#   LONG=1 scripts/remeasure-docs.sh               # also the ensembles and convergence studies
#
# PLANT_ARGS is appended to every `sixbar simulate` run (plant options such as `--dt` or
# `--friction-direction explicit`); the cargo tests and the study example always use the plant's defaults.
# Every command's output is kept in OUT_DIR/<name>.out (stderr in .err); a failed command is
# reported and the others still run. What each figure feeds:
#   gaits.md     side-by-side table (t4, t4_45, rolling45, fastest45), sensitivity paragraph
#                (rolling45_mu*), "Measured runs" and "Robustness" (sweep_*)
#   plant.md     Table 4 metrics (t4), convergence single runs (t4_dt*), symmetry (study_mirror)
#   recording.md the default run (default_run: records, size, lost, queue peak)
#   embedded.md  `scripts/check-embedded.sh` (not run here: it needs the Cortex-M toolchain)
set -uo pipefail

cd "$(dirname "$0")/.."
OUT=${1:-target/remeasure}
mkdir -p "$OUT"
read -r -a EXTRA <<< "${PLANT_ARGS:-}"

cargo build --release --locked -p sixbar-cli -p sixbar-plant -p sixbar-record --examples --bins \
    || exit 1
S=target/release/sixbar
STUDY=target/release/examples/study
failed=()

run() {
    local name=$1
    shift
    echo "== $name: $*" >&2
    if ! "$@" > "$OUT/$name.out" 2> "$OUT/$name.err"; then
        echo "   FAILED (see $OUT/$name.err)" >&2
        failed+=("$name")
    fi
}

sim() {
    local name=$1
    shift
    run "$name" "$S" simulate "$@" "${EXTRA[@]}" --json
}

# gaits.md, side by side
sim t4 --duration 60
sim t4_45 --duration 60 --heading 45
sim rolling45 --gait rolling --heading 45 --duration 60
sim fastest45 --gait rolling --heading 45 --window 2.4 --overlap --duration 60

# gaits.md, sensitivity of the paper-speed run to 0.1 % of static friction
for mu in 0.9009 0.8991; do
    printf 'static_friction = %s\n' "$mu" > "$OUT/robot_mu$mu.toml"
    sim "rolling45_mu$mu" --gait rolling --heading 45 --duration 60 --robot "$OUT/robot_mu$mu.toml"
done

# plant.md, Table 4 at other steps (single runs through the controller)
for dt in 1e-3 5e-4 2.5e-4 6.25e-5; do
    sim "t4_dt$dt" --duration 60 --dt "$dt"
done

# gaits.md sweeps (60 s runs each)
run sweep_headings cargo test -q --release --locked -p sixbar-plant --test rolling -- \
    --ignored --nocapture --test-threads 1 sweep_headings_and_speeds
run sweep_robustness cargo test -q --release --locked -p sixbar-plant --test rolling -- \
    --ignored --nocapture --test-threads 1 sweep_robustness

# plant.md, symmetry
run study_mirror "$STUDY" mirror 30

# recording.md, the default run
run default_run cargo run -q --release --locked -p sixbar-record --example default_run -- \
    "$OUT/default-run.log"

if [ -n "${LONG:-}" ]; then
    run study_ensemble_1ms "$STUDY" ensemble 1e-3
    run study_ensemble_explicit_1ms "$STUDY" ensemble 1e-3 1 1 1 explicit
    run study_ensemble "$STUDY" ensemble 1.25e-4
    run rolling_converges cargo test -q --release --locked -p sixbar-plant --test rolling -- \
        --ignored --nocapture converges
    # in the normal suite (not ignored), so no --ignored here
    run table4_ensemble_mean cargo test -q --release --locked -p sixbar-plant --test validation \
        -- --nocapture ensemble_mean
fi

# the simulate runs in the form of gaits.md's tables
python3 - "$OUT" <<'EOF'
import glob, json, os, sys
out = sys.argv[1]
print("\n| run | along (m) | distance (m) | direction (deg) | path (m) | BL/s | tip-overs | "
      "stroke (m) | SPD | drift max / final (m) | peak actuator / string / contact (N) | actions |")
print("|---|---|---|---|---|---|---|---|---|---|---|---|")
for path in sorted(glob.glob(os.path.join(out, "*.out"))):
    try:
        d = json.load(open(path))
        m = d["metrics"]
    except (ValueError, KeyError):
        continue
    r = d.get("rolling") or {}
    acts = f"{r['confirmed']}/{r['actions']}" if r else "-"
    print(f"| {os.path.basename(path)[:-4]} | {m['along_heading_m']:.3f} | {m['distance_m']:.3f} | "
          f"{m['direction_deg']:.1f} | {m['path_length_m']:.3f} | {m['body_lengths_per_s']:.4f} | "
          f"{m['tip_overs']} | {m['total_stroke_m']:.2f} | {m['stroke_per_distance']:.2f} | "
          f"{m['lateral_drift_max_m']:.3f} / {m['lateral_drift_final_m']:.3f} | "
          f"{m['peak_actuator_force_n']:.0f} / {m['peak_string_tension_n']:.0f} / "
          f"{m['peak_contact_force_n']:.1f} | {acts} |")
EOF

for name in sweep_headings sweep_robustness; do
    echo
    echo "## $name"
    sed 's/^test [a-z_]* \.\.\. //' "$OUT/$name.out" 2>/dev/null | grep '^|'
done
echo
echo "## default run (recording.md)"
cat "$OUT/default_run.err" 2>/dev/null
echo
echo "## mirror (plant.md)"
tail -3 "$OUT/study_mirror.out" 2>/dev/null

if [ ${#failed[@]} -gt 0 ]; then
    echo "failed: ${failed[*]}" >&2
    exit 1
fi
