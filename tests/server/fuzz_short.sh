#!/bin/sh
# Short libFuzzer run of the server's request parser and dispatcher
# (tests/server/fuzz_server.c), with AddressSanitizer and UBSan.
#
#   tests/server/fuzz_short.sh            # FUZZ_SECONDS (default 20) of fuzzing
#   FUZZ_SECONDS=600 tests/server/fuzz_short.sh
#
# Builds with clang straight from the sources (no meson build dir needed) into
# a temporary directory, seeds from tests/server/fuzz_corpus, and exits non-zero
# on a crash, leak or sanitizer report (the reproducer is kept and named).
# Exits 77 (meson's "skipped") with a message when clang or libFuzzer is missing.
set -eu
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
seconds=${FUZZ_SECONDS:-20}
CLANG=${CLANG:-clang}

if ! command -v "$CLANG" >/dev/null 2>&1; then
    echo "fuzz_short: SKIP: $CLANG not found (install clang for the libFuzzer run)"
    exit 77
fi
work=$(mktemp -d "${TMPDIR:-/tmp}/tissued-fuzz.XXXXXX")
keep=0
cleanup() { [ "$keep" = 1 ] || rm -rf "$work"; }
trap cleanup EXIT
if ! echo 'int LLVMFuzzerTestOneInput(const unsigned char *d, unsigned long n){(void)d;(void)n;return 0;}' \
        > "$work/probe.c" || ! "$CLANG" -fsanitize=fuzzer "$work/probe.c" -o "$work/probe" 2>/dev/null; then
    echo "fuzz_short: SKIP: $CLANG cannot link -fsanitize=fuzzer (libFuzzer missing)"
    exit 77
fi
for pc in libzmq libcjson; do
    if ! pkg-config --exists "$pc"; then
        echo "fuzz_short: SKIP: pkg-config cannot find $pc"
        exit 77
    fi
done

# The HDF5 layer's server commands (src/server/cmd_h5.c) pull in src/h5 and libhdf5.
extra_src=""
extra_libs=""
if [ -f "$root/src/server/cmd_h5.c" ]; then
    if ! pkg-config --exists hdf5; then
        echo "fuzz_short: SKIP: pkg-config cannot find hdf5 (needed by src/server/cmd_h5.c)"
        exit 77
    fi
    extra_src=$(ls "$root"/src/h5/*.c)
    extra_libs=$(pkg-config --cflags --libs hdf5)
fi
cat > "$work/tissued_build.h" <<H
#define TISSUED_VERSION "fuzz"
#define TISSUED_GIT_HASH "fuzz"
H
echo "fuzz_short: building the target with $CLANG (ASan + UBSan + libFuzzer)"
# shellcheck disable=SC2046
"$CLANG" -std=c17 -g -O1 -D_POSIX_C_SOURCE=200809L -DTISSUED_LIBFUZZER \
    -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined \
    -I"$root/include" -I"$root/src/server" -I"$work" \
    "$root"/src/pool/*.c "$root"/src/engine/*.c "$root"/src/scene/*.c "$root"/src/ensemble/*.c \
    "$root"/src/steady/*.c "$root"/src/server/*.c $extra_src "$here/fuzz_server.c" \
    $(pkg-config --cflags --libs libzmq libcjson) $extra_libs -lm -pthread -o "$work/fuzz_server"

mkdir -p "$work/corpus"
cp "$here"/fuzz_corpus/* "$work/corpus/"
echo "fuzz_short: fuzzing for ${seconds}s"
cd "$work"
if ! ./fuzz_server -max_total_time="$seconds" -max_len=4096 -timeout=10 -rss_limit_mb=2048 \
        -print_final_stats=1 corpus >"$work/fuzz.log" 2>&1; then
    keep=1
    tail -n 60 "$work/fuzz.log"
    echo "fuzz_short: FAILED; reproducer and log kept in $work (run ./fuzz_server <crash-file>)"
    exit 1
fi
grep -E "^stat::number_of_executed_units|^#[0-9]+.*DONE" "$work/fuzz.log" | tail -n 2 || true

# The ZAP handler's decision (src/server/zap.c): a third of the time again. The key loaders'
# errors are td_error values (td_fail: src/engine/params.c).
echo "fuzz_short: building the ZAP target"
"$CLANG" -std=c17 -g -O1 -D_POSIX_C_SOURCE=200809L -DTISSUED_LIBFUZZER \
    -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined \
    -I"$root/include" -I"$root/src/server" "$root/src/server/zap.c" "$root/src/server/keys.c" \
    "$root/src/server/log.c" "$root/src/engine/params.c" "$here/fuzz_zap.c" \
    $(pkg-config --cflags --libs libzmq) -lm -o "$work/fuzz_zap"
mkdir -p "$work/corpus_zap"
cp "$here"/fuzz_corpus_zap/* "$work/corpus_zap/"
if ! ./fuzz_zap -max_total_time=$(( (seconds + 2) / 3 )) -max_len=1024 -timeout=10 \
        -print_final_stats=1 corpus_zap >"$work/fuzz_zap.log" 2>&1; then
    keep=1
    tail -n 60 "$work/fuzz_zap.log"
    echo "fuzz_short: ZAP target FAILED; reproducer and log kept in $work (run ./fuzz_zap <crash-file>)"
    exit 1
fi
grep -E "^stat::number_of_executed_units" "$work/fuzz_zap.log" | tail -n 1 || true
echo "fuzz_short: OK"
