#!/usr/bin/env bash
# Whole test suite: lint, the documentation site's strict build, then pytest in two steps.
#
# 1. Every test but the wall-clock timing ones (`-m "not realtime"`), in parallel with pytest-xdist: the tests pick
#    free ports (tests/conftest.py) and write only under their tmp_path, so workers never collide. This step's
#    result is the suite's result.
# 2. The `realtime` tests alone, one at a time, after step 1 (they measure the wall clock, so they get the machine to
#    themselves). Their result is reported; it fails the run only with --strict-realtime, because on a loaded or
#    shared machine a timing bound can miss for reasons that are not the code's (the tight numbers are
#    `pvtol bench ...`).
#
# With pytest arguments (e.g. `bash scripts/test.sh -m "not sitl" tests/e2e`) only those run, in parallel (one worker
# per CPU; `-n 0` after them runs in this process).
set -euo pipefail
cd "$(dirname "$0")/.."
strict_realtime=0
args=()
for a in "$@"; do
    if [ "$a" = "--strict-realtime" ]; then strict_realtime=1; else args+=("$a"); fi
done
bash scripts/bootstrap.sh
.venv/bin/ruff check .
# The documentation site (mkdocs.yml, docs/): any warning (a broken link or anchor, a page missing from the nav)
# fails the run. Not --quiet: with it MkDocs 1.6 no longer counts the warnings that --strict turns into a failure.
NO_MKDOCS_2_WARNING=1 .venv/bin/mkdocs build --strict --site-dir site
parallel=(-n auto --dist loadgroup)
start=$(date +%s)
if [ "${#args[@]}" -gt 0 ]; then
    exec .venv/bin/python -m pytest -q "${parallel[@]}" "${args[@]}"
fi
.venv/bin/python -m pytest -q "${parallel[@]}" --durations=15 -m "not realtime"
echo "test.sh: step 1 (all but realtime) passed in $(( $(date +%s) - start )) s"
rt_start=$(date +%s)
set +e
.venv/bin/python -m pytest -q -p no:xdist -m "realtime"
rt=$?
set -e
rt_s=$(( $(date +%s) - rt_start ))
if [ "$rt" -eq 0 ]; then
    echo "test.sh: step 2 (realtime) passed in ${rt_s} s; whole suite $(( $(date +%s) - start )) s"
elif [ "$strict_realtime" -eq 1 ]; then
    echo "test.sh: step 2 (realtime) FAILED (exit $rt) in ${rt_s} s (--strict-realtime)"
    exit "$rt"
else
    echo "test.sh: step 2 (realtime) FAILED (exit $rt) in ${rt_s} s: reported, not counted (timing on this machine;"
    echo "         rerun with --strict-realtime on a quiet machine to make it count)"
fi
