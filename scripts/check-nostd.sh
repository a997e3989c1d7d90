#!/usr/bin/env bash
# The no_std leak check (issue 2, "Checks").
#
# Builds crates/sixbar-nostd-check - a #![no_std] #![no_main] Linux binary with its own panic
# handler, no allocator, its own _start (linked with -nostartfiles) and panic = "abort" - that
# uses every no_std crate (sixbar-model, sixbar-hal, sixbar-control, sixbar-msgs), in the dev
# and release profiles, and runs it: it plays Table 4 on the mock bank and prints the digest of
# the commanded lengths. If std leaks into any of those crates the link fails with a duplicate
# `panic_impl` lang item; if an allocator is needed it fails with "no global memory allocator".
#
# Then it proves that the check is not vacuous: the same binary with a deliberately std-linking
# dependency (feature leak-std) and with an allocating one (feature leak-alloc) must fail to
# build with exactly those errors. Finally the freestanding digest is compared with the host
# CLI's `sixbar gait --digest` (same controller, std build, other optimisation level).
#
# Usage: scripts/check-nostd.sh [--no-self-test] [--no-host-compare]
# Installs nothing; needs cargo and a C linker driver (cc) as for any Rust host build.
set -euo pipefail
cd "$(dirname "$0")/.."

self_test=1
host_compare=1
for a in "$@"; do
    case "$a" in
        --no-self-test) self_test=0 ;;
        --no-host-compare) host_compare=0 ;;
        *) echo "usage: $0 [--no-self-test] [--no-host-compare]" >&2; exit 2 ;;
    esac
done

manifest=crates/sixbar-nostd-check/Cargo.toml
target_dir=target/nostd-check
log=$(mktemp)
trap 'rm -f "$log"' EXIT

check_build() { cargo build --manifest-path "$manifest" --target-dir "$target_dir" "$@"; }

digest=""
for profile in dev release; do
    flags=()
    dir=debug
    if [ "$profile" = release ]; then
        flags=(--release)
        dir=release
    fi
    echo "check-nostd: building the no_std check ($profile)"
    check_build "${flags[@]}"
    bin="$target_dir/$dir/sixbar-nostd-check"
    if ldd_out=$(readelf -d "$bin" 2>/dev/null | grep NEEDED); then
        echo "check-nostd: FAILED: $bin needs shared libraries:" >&2
        echo "$ldd_out" >&2
        exit 1
    fi
    set +e
    out=$("$bin")
    rc=$?
    set -e
    echo "$out"
    if [ $rc -ne 0 ] || [[ "$out" != "sixbar-nostd-check: ok "* ]]; then
        echo "check-nostd: FAILED: $bin exited with $rc" >&2
        exit 1
    fi
    d=$(sed -n 's/.*\(fnv1a64=0x[0-9a-f]* ticks=[0-9]*\).*/\1/p' <<<"$out")
    if [ -n "$digest" ] && [ "$d" != "$digest" ]; then
        echo "check-nostd: FAILED: dev and release digests differ: $digest vs $d" >&2
        exit 1
    fi
    digest=$d
done

if [ $self_test -eq 1 ]; then
    for leak in "leak-std:found duplicate lang item \`panic_impl\`" \
                "leak-alloc:no global memory allocator found"; do
        feature=${leak%%:*}
        expect=${leak#*:}
        echo "check-nostd: self-test: a build with feature $feature must fail"
        if check_build --features "$feature" >"$log" 2>&1; then
            echo "check-nostd: FAILED: the $feature build succeeded, the check would not see that leak" >&2
            exit 1
        fi
        if ! grep -qF "$expect" "$log"; then
            echo "check-nostd: FAILED: the $feature build failed, but not with '$expect':" >&2
            tail -20 "$log" >&2
            exit 1
        fi
        echo "check-nostd: self-test: $feature refused: $expect"
    done
fi

if [ $host_compare -eq 1 ]; then
    echo "check-nostd: comparing with the host CLI (sixbar gait --digest)"
    host=$(cargo run --quiet -p sixbar-cli -- gait --digest)
    if [ "$host" != "$digest" ]; then
        echo "check-nostd: FAILED: host '$host' differs from no_std '$digest'" >&2
        exit 1
    fi
    echo "check-nostd: host and no_std builds agree: $digest"
fi
echo "check-nostd: ok"
