#!/usr/bin/env bash
# A recording that cannot be written mid-run (here: the file-size limit, with
# SIGXFSZ ignored so write() fails with EFBIG) ends the run with exit 1 and a
# "write failed" message, not exit 2 (bad scene) and not a crash.
set -u
tissued="$1"
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
cat > "$dir/scene.json" <<'JSON'
{"tissue": {"cells": 400, "prepare": {"time": 0, "relax_time": 0}},
 "protocol": [{"for": {"steps": 20000}}], "observe": {"every": 10, "snapshot_every": 100}}
JSON
(trap '' XFSZ; ulimit -f 256; exec "$tissued" run "$dir/scene.json" --out "$dir/run.h5") \
  >/dev/null 2>"$dir/err"
rc=$?
if [ "$rc" -ne 1 ]; then
  echo "expected exit 1 for a failed write, got $rc"; cat "$dir/err"; exit 1
fi
if ! grep -q "write failed" "$dir/err"; then
  echo "message should say the write failed:"; cat "$dir/err"; exit 1
fi
echo "ok: exit 1, $(grep -m1 'write failed' "$dir/err" | cut -c1-120)"
