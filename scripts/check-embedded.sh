#!/usr/bin/env bash
# The controller on a Cortex-M4F: cross-build, run in QEMU, compare with the host bit for bit.
# See docs/embedded.md for what each figure means.
#
# Installs nothing. It needs Debian's Rust 1.96 with the std sources, its LLVM tools and linker,
# and QEMU (`.ci/run` installs them):
#   apt-get install -y --no-install-recommends rustc-web cargo-web rust-web-src rust-web-llvm \
#       lld-22 qemu-system-arm ca-certificates
#
# Steps (each command is printed before it runs):
#   0. host side of the rolling-gait check (processor-in-the-loop replay): run the unit tests of
#      the tip table's encoding (sixbar-control, feature postcard: the firmware embeds the table
#      derived at build time) and of the trace format; run the closed-loop rolling gait against
#      the plant with `sixbar simulate
#      ... --record` (PIL_SIM_ARGS); turn the log into a compact trace of every reading the
#      controller saw plus the host's command digest (crates/sixbar-record/examples/pil_trace.rs,
#      which also checks that the run has at least PIL_MIN_TIPS confirmed tip-overs);
#   1. cross-build firmware-sim/cortex-m for thumbv7em-none-eabihf with Debian's toolchain,
#      selected per command (rustup's cargo/rustc stay the default for the host workspace), into
#      firmware-sim/cortex-m/target; its build.rs derives the rolling gait's tip table on the
#      host and embeds its postcard encoding. The checked image has the `derive-check` feature;
#      also two self-test images with an injected panic and an injected HardFault;
#   2. run the firmware in QEMU (mps2-an386: Cortex-M4 + FPU, semihosting, instruction counting)
#      under a timeout: the whole Table 4 cycle at 1 kHz against the no_std MockBank; the
#      embedded tip table decoded and validated (what a board does at boot); the rolling gait,
#      the unchanged Controller<RollingGait> with that table fed the embedded trace tick by
#      tick; then the table derived once more on the target, which must equal the embedded
#      (host-derived) one bit for bit. It must exit 0 and print `result: ok`. The self-test
#      images (built without the trace and the derive check) must exit 1 with `result: FAIL`;
#   3. compute the host digest with `sixbar gait --digest` (same controller, same reference run);
#   4. compare the digests (they must be bit-identical), for Table 4 and for the rolling gait
#      (and its counters and events); print flash/RAM use, stack depth, instructions per
#      controller tick, of decoding the tip table and of deriving it;
#   5. audit the image for panicking paths inlined from the sixbar crates (there must be none).
# Exits non-zero on any failure or mismatch.
#
# Environment: QEMU_TIMEOUT_S (default 300), ICOUNT_SHIFT (default 6, see docs/embedded.md),
# PANIC_AUDIT=warn (report panic sites without failing), PIL_SIM_ARGS (the `sixbar simulate`
# options of the replayed run, default below), PIL_MIN_TIPS (default 3).
set -euo pipefail

ROOT="$(cd "$(dirname "$0")/.." && pwd)"
FW="$ROOT/firmware-sim/cortex-m"
TARGET=thumbv7em-none-eabihf
OUT="$FW/target/$TARGET/release"
QEMU_TIMEOUT_S="${QEMU_TIMEOUT_S:-300}"
ICOUNT_SHIFT="${ICOUNT_SHIFT:-6}"

# The closed-loop run the rolling-gait check replays: the fastest rolling gait of docs/gaits.md
# (2.4 s STEP windows, overlapping actions) toward 45 degrees for 20 s: five tips, 20 000 ticks.
read -r -a PIL_ARGS <<<"${PIL_SIM_ARGS:---gait rolling --heading 45 --window 2.4 --overlap --duration 20}"
PIL_MIN_TIPS="${PIL_MIN_TIPS:-3}"
TRACE="$FW/target/rolling.trace"

DEB_RUSTC=/usr/bin/rustc
DEB_CARGO=/usr/bin/cargo
LLVM_BIN=/usr/lib/llvm-22/bin # llvm-22 is a dependency of rust-web-llvm

die() { printf 'check-embedded: FAIL: %s\n' "$*" >&2; exit 1; }
run() { printf '+ %s\n' "$*" >&2; "$@"; }

# --- what must be there (nothing is installed here) ---------------------------------------------
[ -x "$DEB_RUSTC" ] || die "$DEB_RUSTC missing (apt-get install rustc-web)"
[ -x "$DEB_CARGO" ] || die "$DEB_CARGO missing (apt-get install cargo-web)"
CORE_SRC="$("$DEB_RUSTC" --print sysroot)/lib/rustlib/src/rust/library/core"
[ -d "$CORE_SRC" ] || die "core sources missing at $CORE_SRC (apt-get install rust-web-src)"
command -v rust-lld >/dev/null || die "rust-lld missing (apt-get install lld-22 rust-web-llvm)"
command -v qemu-system-arm >/dev/null || die "qemu-system-arm missing (apt-get install qemu-system-arm)"
for t in llvm-size llvm-objdump llvm-addr2line; do
    [ -x "$LLVM_BIN/$t" ] || die "$LLVM_BIN/$t missing (apt-get install llvm-22)"
done
command -v cargo >/dev/null || die "host cargo (rustup) missing"

# build_fw NAME [FEATURE] [TRACE]: cross-builds the firmware (with FEATURE, embedding the
# rolling-gait TRACE) and copies it to target/NAME.elf.
build_fw() {
    local name=$1 features=${2:-} trace=${3:-}
    (
        cd "$FW"
        # Debian's cargo with Debian's rustc; RUSTC_BOOTSTRAP=1 unlocks -Zbuild-std on this
        # stable toolchain. Outside variables that would redirect or alter the build are cleared.
        run env -u RUSTFLAGS -u CARGO_BUILD_RUSTFLAGS -u CARGO_ENCODED_RUSTFLAGS -u CARGO_BUILD_TARGET \
            -u CARGO_TARGET_DIR SIXBAR_PIL_TRACE="$trace" RUSTC="$DEB_RUSTC" RUSTC_BOOTSTRAP=1 \
            "$DEB_CARGO" build -Zbuild-std=core --target "$TARGET" --release --target-dir "$FW/target" \
            ${features:+--features "$features"}
    )
    [ -f "$OUT/sixbar-firmware-cortex-m" ] || die "no firmware image in $OUT"
    cp "$OUT/sixbar-firmware-cortex-m" "$FW/target/$name.elf"
}

# run_fw NAME: runs target/NAME.elf in QEMU, output to target/NAME.log; returns QEMU's status.
run_fw() {
    local name=$1 rc=0
    local cmd=(timeout --kill-after=5 "$QEMU_TIMEOUT_S" qemu-system-arm
        -machine mps2-an386 -cpu cortex-m4
        -nographic -monitor none -serial none
        -semihosting-config enable=on,target=native
        -icount shift="$ICOUNT_SHIFT"
        -kernel "$FW/target/$name.elf")
    printf '+ %s > %s\n' "${cmd[*]}" "firmware-sim/cortex-m/target/$name.log" >&2
    "${cmd[@]}" >"$FW/target/$name.log" 2>&1 || rc=$?
    return "$rc"
}

# panic_sites ELF: prints the panic call sites inlined from the sixbar crates or the firmware,
# each with its inline chain; sets N_SITES (all sites) and N_OURS.
panic_sites() {
    local elf=$1 sites
    local fns='core::panicking::[^>+]*|core::slice::index::slice_index_fail|core::option::unwrap_failed|core::result::unwrap_failed|core::option::expect_failed|core::result::expect_failed|core::cell::panic_[a-z_]*'
    # every branch (bl/b/b<cond>) whose target is one of core's panic entry points
    sites="$("$LLVM_BIN/llvm-objdump" -d --no-show-raw-insn -C "$elf" |
        awk -v re="<($fns)>" '$2 ~ /^b/ && match($0, re) { a = $1; sub(/:$/, "", a); print "0x" a }')"
    N_SITES=$(printf '%s' "$sites" | grep -c . || true)
    PANIC_REPORT=""
    if [ "$N_SITES" -gt 0 ]; then
        # shellcheck disable=SC2086 # one address per word
        PANIC_REPORT="$("$LLVM_BIN/llvm-addr2line" -e "$elf" -f -i -C -a $sites | awk -v root="$ROOT/" '
            function flush() { if (site != "" && ours) printf "%s%s", head, chain }
            /^0x[0-9a-f]+$/ { flush(); site = $0; head = "  site " $0 "\n"; chain = ""; ours = 0; odd = 1; next }
            odd { fn = $0; odd = 0; next }
            {
                loc = $0; sub(root, "", loc); odd = 1
                chain = chain "      " fn "  @ " loc "\n"
                if (loc ~ /^crates\/sixbar-|^firmware-sim\/cortex-m\/src\//) ours = 1
            }
            END { flush() }')"
    fi
    N_OURS=$(printf '%s' "$PANIC_REPORT" | grep -c '^  site' || true)
}

# --- 0. host: the closed-loop rolling run and its trace ---------------------------------------
echo "== 0. host: tip table encoding tests; closed-loop rolling run (sixbar simulate ${PIL_ARGS[*]}) and its trace"
mkdir -p "$FW/target"
printf '+ %s > %s\n' "cargo test --quiet --locked -p sixbar-control --features postcard --lib tipmodel::" \
    "firmware-sim/cortex-m/target/table-tests.log" >&2
(cd "$ROOT" && cargo test --quiet --locked -p sixbar-control --features postcard --lib tipmodel::) \
    >"$FW/target/table-tests.log" 2>&1 ||
    die "the tip table's tests failed: $(tail -n 20 "$FW/target/table-tests.log")"
echo "  tip table tests: $(grep -m1 -o 'test result: .*passed[^;]*' "$FW/target/table-tests.log")"
printf '+ %s > %s\n' "cargo test --quiet --locked -p sixbar-record --example pil_trace" \
    "firmware-sim/cortex-m/target/pil-tests.log" >&2
(cd "$ROOT" && cargo test --quiet --locked -p sixbar-record --example pil_trace) >"$FW/target/pil-tests.log" 2>&1 ||
    die "the trace format's tests failed: $(tail -n 20 "$FW/target/pil-tests.log")"
echo "  trace format tests: $(grep -m1 -o 'test result: .*passed[^;]*' "$FW/target/pil-tests.log")"
(cd "$ROOT" && run cargo run --quiet --locked -p sixbar-cli -- simulate "${PIL_ARGS[@]}" \
    --record "$FW/target/rolling.log" --json >"$FW/target/rolling.json") ||
    die "the host run 'sixbar simulate ${PIL_ARGS[*]} --record' failed"
echo "  plant: $(grep -m1 -o '"tip_overs": [0-9]*' "$FW/target/rolling.json" | tr -d '"') (resting-face changes, ground truth)"
(cd "$ROOT" && run cargo run --quiet --locked -p sixbar-record --example pil_trace -- \
    "$FW/target/rolling.log" "$TRACE.new" "${PIL_ARGS[@]}" --min-tips "$PIL_MIN_TIPS") >"$FW/target/pil-trace.log" ||
    die "making the rolling-gait trace failed (see above)"
sed 's/^/  host| /' "$FW/target/pil-trace.log"
# an unchanged trace keeps its time stamp, so the firmware is not rebuilt for nothing
if cmp -s "$TRACE.new" "$TRACE"; then rm "$TRACE.new"; else mv "$TRACE.new" "$TRACE"; fi

# --- 1. cross-build ---------------------------------------------------------------------------
echo "== 1. cross-build ($("$DEB_RUSTC" --version))"
build_fw inject-panic inject-panic
build_fw inject-hardfault inject-hardfault
build_fw firmware derive-check "$TRACE" # last, so that target/.../release/sixbar-firmware-cortex-m is the real image
ELF="$FW/target/firmware.elf"

# --- 2. run in QEMU ---------------------------------------------------------------------------
echo "== 2. QEMU run (timeout ${QEMU_TIMEOUT_S} s, -icount shift=$ICOUNT_SHIFT)"
QEMU_RC=0
run_fw firmware || QEMU_RC=$?
LOG="$FW/target/firmware.log"
sed 's/^/  fw| /' "$LOG"
case $QEMU_RC in
    0) ;;
    124 | 137) die "QEMU timed out after ${QEMU_TIMEOUT_S} s (firmware hung)" ;;
    *) die "firmware exited with status $QEMU_RC" ;;
esac
grep -qx 'result: ok' "$LOG" || die "firmware exited 0 but did not print 'result: ok'"
fw_field() { sed -n "s/^$1: //p" "$LOG" | head -n1; }

echo "-- self-tests: an injected panic and an injected HardFault must fail the run"
for t in inject-panic inject-hardfault; do
    rc=0
    run_fw "$t" || rc=$?
    why="$(grep -m1 '^result: FAIL' "$FW/target/$t.log" || true)"
    [ "$rc" -eq 1 ] && [ -n "$why" ] || die "$t: expected exit status 1 and 'result: FAIL', got $rc: $(tail -n3 "$FW/target/$t.log")"
    echo "  $t: exit status $rc, $why"
done
panic_sites "$FW/target/inject-panic.elf"
[ "$N_OURS" -ge 1 ] || die "the panic-site audit did not find the injected panic"
echo "  inject-panic: the panic-site audit finds the injected site"

# --- 3. host digest ---------------------------------------------------------------------------
echo "== 3. host digest (same controller, same reference run: sixbar_control::run_on_mock)"
HOST_OUT="$(cd "$ROOT" && run cargo run --quiet --locked -p sixbar-cli -- gait --digest)" ||
    die "the host run 'cargo run -p sixbar-cli -- gait --digest' failed"
printf '  host| %s\n' "$HOST_OUT"
digest_of() { printf '%s\n' "$1" | grep -o -m1 -E 'fnv1a64=0x[0-9a-f]+ ticks=[0-9]+' || true; }
HOST_DIGEST="$(digest_of "$HOST_OUT")"
FW_DIGEST="$(digest_of "$(fw_field digest)")"
[ -n "$HOST_DIGEST" ] || die "host printed no 'fnv1a64=0x... ticks=N'"
[ -n "$FW_DIGEST" ] || die "firmware printed no 'digest: fnv1a64=0x... ticks=N'"

# --- 4. compare and report --------------------------------------------------------------------
echo "== 4. results"
echo "digest    firmware $FW_DIGEST"
echo "digest    host     $HOST_DIGEST"
[ "$FW_DIGEST" = "$HOST_DIGEST" ] || die "digest mismatch: the target computes different commands than the host"

# the rolling gait: the firmware's replay of the host's closed-loop readings
host_field() { sed -n "s/^pil-trace: $1//p" "$FW/target/pil-trace.log" | head -n1; }
R_HOST="$(host_field 'host digest ' | grep -o -E 'fnv1a64=0x[0-9a-f]+ ticks=[0-9]+' || true)"
R_FW="$(fw_field rolling-digest | grep -o -E 'fnv1a64=0x[0-9a-f]+ ticks=[0-9]+' || true)"
[ -n "$R_HOST" ] || die "the trace generator printed no host digest"
[ -n "$R_FW" ] || die "the firmware printed no 'rolling-digest:' (was the trace embedded?)"
echo "rolling   firmware $R_FW"
echo "rolling   host     $R_HOST   (sixbar simulate ${PIL_ARGS[*]})"
[ "$R_FW" = "$R_HOST" ] || die "rolling-gait digest mismatch: the target's commands differ from the host's closed loop"
S_HOST="$(host_field 'host gait ')" S_FW="$(fw_field rolling-stats)"
echo "          gait counters $S_FW"
[ -n "$S_FW" ] && [ "$S_FW" = "$S_HOST" ] || die "rolling-gait counters differ: firmware '$S_FW', host '$S_HOST'"
if ! EVENTS_DIFF="$(diff <(sed -n 's/^pil-trace: event //p' "$FW/target/pil-trace.log") \
    <(sed -n 's/^rolling-event: //p' "$LOG"))"; then
    die "rolling-gait events differ between host (<) and firmware (>):"$'\n'"$EVENTS_DIFF"
fi
N_TIPS="$(printf '%s\n' "$S_FW" | sed -n 's/.*confirmed=\([0-9]*\).*/\1/p')"
[ "${N_TIPS:-0}" -ge "$PIL_MIN_TIPS" ] || die "only ${N_TIPS:-0} confirmed tip-overs replayed (PIL_MIN_TIPS=$PIL_MIN_TIPS)"
echo "          $N_TIPS confirmed tip-overs, the same events on both sides:"
sed -n 's/^rolling-event: /            /p' "$LOG"

echo "sections  ($LLVM_BIN/llvm-size -A -d firmware-sim/cortex-m/target/firmware.elf)"
SIZES="$("$LLVM_BIN/llvm-size" -A -d "$ELF")"
sec() { printf '%s\n' "$SIZES" | awk -v s="$1" '$1 == s { print $2; f = 1 } END { if (!f) print 0 }'; }
VT=$(sec .vector_table) TEXT=$(sec .text) RODATA=$(sec .rodata) DATA=$(sec .data) BSS=$(sec .bss) UNINIT=$(sec .uninit)
printf '  %-14s %8s bytes\n' .vector_table "$VT" .text "$TEXT" .rodata "$RODATA" .data "$DATA" .bss "$BSS" .uninit "$UNINIT"
printf '  flash  (.vector_table + .text + .rodata + .data) %8d bytes\n' $((VT + TEXT + RODATA + DATA))
TRACE_BYTES="$(fw_field rolling-trace | sed -n 's/^\([0-9]*\) bytes.*/\1/p')"
printf '    of which the embedded rolling-gait trace       %8d bytes (flash without it %d bytes)\n' \
    "${TRACE_BYTES:-0}" $((VT + TEXT + RODATA + DATA - ${TRACE_BYTES:-0}))
printf '  static RAM (.data + .bss + .uninit)              %8d bytes\n' $((DATA + BSS + UNINIT))
echo "stack     $(fw_field stack)"
echo "          $(fw_field tip-table-stack)"
echo "          $(fw_field rolling-stack)"
echo "per tick  $(fw_field instructions-per-tick)"
echo "          mock HAL $(fw_field instructions-mock)"
echo "          loop     $(fw_field instructions-loop)"
echo "          profile  $(fw_field instructions-profile)"
echo "          rolling  $(fw_field instructions-rolling)"
echo "table     $(fw_field tip-table)"
LOAD_I="$(fw_field tip-table | sed -n 's/.* decoded and validated in \([0-9]*\) instructions.*/\1/p')"
[ -n "$LOAD_I" ] || die "the firmware printed no 'tip-table: ... decoded and validated in N instructions'"
echo "          = $((LOAD_I / 100)) us at 100 MHz and one instruction per cycle (a lower bound), at boot"
echo "derive    $(fw_field tip-table-derive)"
DERIVE_I="$(fw_field tip-table-derive | sed -n 's/^TipTable::derive(paper robot) on the target \([0-9]*\) instructions.*bit for bit.*/\1/p')"
[ -n "$DERIVE_I" ] || die "the firmware did not show that its own TipTable::derive equals the embedded table bit for bit"
echo "          = $((DERIVE_I / 100000)) ms at 100 MHz and one instruction per cycle (a lower bound), if it were derived at boot"
echo "state     $(fw_field state)"
echo "          $(fw_field rolling-sizes)"

# --- 5. panic-site audit ----------------------------------------------------------------------
# Every branch into core's panic entry points left in the linked image is a place where the
# compiler could not prove an index, unwrap or division safe. Those inlined from the sixbar
# crates (or this firmware) are listed with their inline chain from the debug info and fail the
# check unless PANIC_AUDIT=warn. The others belong to core (float formatting of the output).
echo "== 5. panic sites in the image"
panic_sites "$ELF"
echo "  $N_SITES branch sites into core's panic functions, $N_OURS of them inlined from the sixbar crates or the firmware"
if [ "$N_OURS" -gt 0 ]; then
    printf '%s\n' "$PANIC_REPORT"
    [ "${PANIC_AUDIT:-strict}" = warn ] || die "panicking paths of the sixbar crates are linked into the firmware (PANIC_AUDIT=warn reports only)"
fi

echo "check-embedded: OK (firmware and host digests are bit-identical)"
