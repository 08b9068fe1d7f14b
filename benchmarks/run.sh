#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Benchmarks of `make bench` (which builds first; this script builds nothing):
#   1. the CLI's `make bake` (sparkle bake of the default configuration) wall time, cold (an empty
#      PoCL kernel cache and an empty cache of simulated visible fractions, fresh folders per run),
#      a new paint (warm kernels, no visible-fraction cache: SPARKLE_CACHE_DIR=none) and warm (the
#      caches one cold run filled), N runs each: median, min, max;
#   2. the library benchmarks BM_DefaultBake, BM_ShapeTable and BM_WriteLut per codec (bench_bake,
#      default PoCL devices);
#   3. BM_HeavyBake on one and on two equal single-threaded PoCL devices (POCL_DEVICES=basic and
#      "basic basic", POCL_MAX_PTHREAD_COUNT=1), alternating one bake each for HEAVY_ROUNDS rounds
#      (default 5): speed-up T1/T2 and parallel efficiency T1/(2·T2) per round, median and spread;
#   4. a CLI heavy bake (HEAVY_CLI) on "basic basic" for its per-device share lines; then the
#      OpenCL bake of HEAVY against the same maths compiled on the host with OpenMP (cpu_baseline,
#      BASELINE_ROUNDS alternating rounds, default 3): ratio, texels/s, FLOPs per texel counted,
#      fraction of the measured FP32 peak and write bandwidth;
#   5. speed against accuracy (benchmarks/speed_accuracy.py): whole CLI bakes at many settings, each
#      timed and checked, into benchmarks/results/speed_accuracy.{csv,md,png};
#   6. `sparkle render` of the default scene at 1920 x 1080 from the default LUT, N runs: the render
#      alone (the CLI's render_s) and the whole command (with the EXR and PNG written); then the
#      frame's sparkle shading by the GLSL (headless EGL) and by the consumer (glsl_frame);
# then prints a summary and writes it to benchmarks/results/latest.md.
#
# Environment: BUILD (build folder, default build, relative to the source tree unless absolute),
# N (runs per CLI timing, default 7), HEAVY (TH,TD,PD,LEVELS of BM_HeavyBake, default
# 768,64,32,10: about 5 s on one basic device, a 2.08 GB LUT in memory), HEAVY_CLI (the same for
# step 4, default 256,64,16,10: a 0.35 GB LUT written to the temp folder), SKIP_CLI_HEAVY=1,
# SKIP_SPEED_ACCURACY=1 (step 5; RUNS, REF, SAMPLES, ONLY: see benchmarks/speed_accuracy.py),
# QUIET_WAIT (seconds, default 0: before each timed section wait at most this long for the CPUs to
# be 95 % idle, for shared machines).
#
# Noise: the summary gives, per section, the share of the machine's CPU time that other processes
# used meanwhile (from /proc/stat minus this script's own children); 50 % on 2 CPUs is a whole core
# taken, which halves a two-device run. Rerun when it is not near 0.
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
BUILD=${BUILD:-build}
[[ $BUILD = /* ]] || BUILD=$ROOT/$BUILD
N=${N:-7}
HEAVY=${HEAVY:-768,64,32,10}
HEAVY_CLI=${HEAVY_CLI:-256,64,16,10}
SPARKLE=$BUILD/sparkle
BENCH=$BUILD/benchmarks/bench_bake
for exe in "$SPARKLE" "$BENCH" "$BUILD/benchmarks/glsl_frame" "$BUILD/benchmarks/cpu_baseline"; do
  if [[ ! -x $exe ]]; then
    echo "benchmarks/run.sh: $exe not found: build first (make bench, or cmake --build $BUILD)" >&2
    exit 1
  fi
done
if [[ -z ${EPOCHREALTIME:-} ]]; then
  echo "benchmarks/run.sh: needs bash 5 (EPOCHREALTIME)" >&2
  exit 1
fi

# PoCL only, as the tests do; the kernel caches are this script's own temp folders.
export OCL_ICD_VENDORS=${OCL_ICD_VENDORS:-/etc/OpenCL/vendors/pocl.icd}
TMP=$(mktemp -d "${TMPDIR:-/tmp}/sparkle-bench.XXXXXX")
trap 'rm -rf "$TMP"' EXIT
RESULTS=$ROOT/benchmarks/results
mkdir -p "$RESULTS"
IFS=, read -r H_TH H_TD H_PD H_LV <<<"$HEAVY_CLI"
HEAVY_OPTS=(--theta-h-res "$H_TH" --theta-d-res "$H_TD" --phi-d-res "$H_PD" --levels "$H_LV")

log() { echo "== $*" >&2; }

# Median, min and max of numbers on stdin, one a line: "median min max".
stats() {
  sort -g | awk '{ v[NR] = $1 } END {
    if (NR == 0) { print "nan nan nan"; exit }
    m = NR % 2 ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2
    printf "%.3f %.3f %.3f\n", m, v[1], v[NR] }'
}

# Wall seconds of one command (stdout and stderr to files under $TMP).
wall() {
  local t0=$EPOCHREALTIME status=0
  "$@" >"$TMP/last.out" 2>"$TMP/last.err" || status=$?
  local t1=$EPOCHREALTIME
  if ((status != 0)); then
    echo "benchmarks/run.sh: failed (exit $status): $*" >&2
    cat "$TMP/last.err" >&2
    exit 1
  fi
  awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.4f\n", b - a }'
}

QUIET_WAIT=${QUIET_WAIT:-0}
CLK_TCK=$(getconf CLK_TCK)
# cpu_mark VAR: "busy-jiffies total-jiffies own-children-cpu-seconds" now. `times` runs in this
# shell: it counts every finished descendant.
cpu_mark() {
  times >"$TMP/times"
  local own stat
  own=$(tail -1 "$TMP/times" | awk '{ s = 0; for (i = 1; i <= 2; ++i) { split($i, a, "m"); s += a[1] * 60 + a[2] } print s }')
  stat=$(awk '/^cpu / { print $2 + $3 + $4 + $7 + $8 + $9, $2 + $3 + $4 + $5 + $6 + $7 + $8 + $9 }' /proc/stat)
  printf -v "$1" '%s %s' "$stat" "$own"
}
# others_pct BEFORE AFTER: % of all CPUs' time other processes used between two marks.
others_pct() {
  awk -v a="$1" -v b="$2" -v hz="$CLK_TCK" 'BEGIN {
    split(a, x, " "); split(b, y, " "); busy = y[1] - x[1]; total = y[2] - x[2]
    if (total <= 0) { print "n/a"; exit }
    v = (busy - (y[3] - x[3]) * hz) / total * 100; printf "%.0f", v < 0 ? 0 : v }'
}
# Before a timed section: wait (at most QUIET_WAIT s) until the CPUs are 95 % idle over 2 s.
wait_quiet() {
  ((QUIET_WAIT > 0)) || return 0
  local end=$((SECONDS + QUIET_WAIT)) a b
  while ((SECONDS < end)); do
    a=$(awk '/^cpu / { print $5 + $6, $2 + $3 + $4 + $5 + $6 + $7 + $8 + $9 }' /proc/stat)
    sleep 2
    b=$(awk '/^cpu / { print $5 + $6, $2 + $3 + $4 + $5 + $6 + $7 + $8 + $9 }' /proc/stat)
    awk -v a="$a" -v b="$b" 'BEGIN { split(a, x, " "); split(b, y, " ")
      exit !((y[1] - x[1]) >= 0.95 * (y[2] - x[2])) }' && return 0
  done
  log "the CPUs did not become idle within QUIET_WAIT=$QUIET_WAIT s; timing anyway"
}
declare -A OTHERS
begin_section() { wait_quiet; cpu_mark MARK; }
end_section() { local now; cpu_mark now; OTHERS[$1]=$(others_pct "$MARK" "$now"); }

LOAD_BEFORE=$(cut -d' ' -f1-3 /proc/loadavg)

# ---- 1. CLI default bake, cold and warm ------------------------------------------------------
log "CLI default bake, cold caches (fresh POCL_CACHE_DIR and SPARKLE_CACHE_DIR per run), $N runs"
begin_section
: >"$TMP/cold.txt"
for ((i = 0; i < N; ++i)); do
  cache=$TMP/cache-cold-$i
  mkdir -p "$cache"
  POCL_CACHE_DIR=$cache SPARKLE_CACHE_DIR=$cache/sparkle wall "$SPARKLE" bake -q -o "$TMP/lut.exr" |
    tee -a "$TMP/cold.txt" >&2
done
end_section cold
WARM_CACHE=$TMP/cache-cold-$((N - 1))
log "CLI default bake as a new paint (warm kernel cache, SPARKLE_CACHE_DIR=none), $N runs"
begin_section
: >"$TMP/paint.txt"
for ((i = 0; i < N; ++i)); do
  POCL_CACHE_DIR=$WARM_CACHE SPARKLE_CACHE_DIR=none wall "$SPARKLE" bake -q -o "$TMP/lut.exr" |
    tee -a "$TMP/paint.txt" >&2
done
end_section paint
log "CLI default bake, warm caches (the last cold run's folders), $N runs"
begin_section
: >"$TMP/warm.txt"
for ((i = 0; i < N; ++i)); do
  POCL_CACHE_DIR=$WARM_CACHE SPARKLE_CACHE_DIR=$WARM_CACHE/sparkle wall "$SPARKLE" bake -q -o "$TMP/lut.exr" |
    tee -a "$TMP/warm.txt" >&2
done
end_section warm
read -r COLD_MED COLD_MIN COLD_MAX < <(stats <"$TMP/cold.txt")
read -r WARM_MED WARM_MIN WARM_MAX < <(stats <"$TMP/warm.txt")
read -r PAINT_MED PAINT_MIN PAINT_MAX < <(stats <"$TMP/paint.txt")
# One more warm run, not quiet, for the CLI's own breakdown and device lines.
POCL_CACHE_DIR=$WARM_CACHE SPARKLE_CACHE_DIR=$WARM_CACHE/sparkle wall "$SPARKLE" bake -o "$TMP/lut.exr" >/dev/null
WARM_BREAKDOWN=$(grep -E '^(time:|device )' "$TMP/last.out" || true)

# ---- 2 and 3. Library benchmarks -------------------------------------------------------------
# The CSV file: the context lines, then the header (name,iterations,real_time,cpu_time,time_unit,
# ...,counters) and one row per statistic; the quoted names have no comma.
# field FILE BENCH_STAT COLUMN: COLUMN of the row "BENCH/.../real_time_STAT" (STAT: mean, median,
# stddev, cv, min, max).
field() {
  awk -F, -v key="$2" -v col="$3" '
    BEGIN { i = match(key, /_[a-z]+$/); bench = substr(key, 1, i - 1) "/"; stat = substr(key, i) }
    $1 == "name" { for (i = 1; i <= NF; ++i) { h = $i; gsub(/"/, "", h); c[h] = i }; header = 1; next }
    !header { next }
    { name = $1; gsub(/"/, "", name) }
    index(name, bench) == 1 && substr(name, length(name) - length(stat) + 1) == stat {
      if (col in c && $(c[col]) != "") print $(c[col]); else print "nan"; exit }' "$1"
}
run_bench() {  # OUT.csv FILTER [env assignments...]
  local out=$1 filter=$2
  shift 2
  env "$@" POCL_CACHE_DIR="$WARM_CACHE" SPARKLE_CACHE_DIR="$WARM_CACHE/sparkle" SPARKLE_BENCH_HEAVY="$HEAVY" "$BENCH" \
    --benchmark_filter="$filter" --benchmark_out="$out" --benchmark_out_format=csv \
    2> >(grep -v 'Library was built as DEBUG' >&2)
}
log "bench_bake: BM_DefaultBake, BM_ShapeTable, BM_WriteLut (POCL_DEVICES=${POCL_DEVICES:-unset: PoCL default})"
begin_section
run_bench "$TMP/default.csv" '^BM_(DefaultBake|ShapeTable)' >&2
# A CSV file of its own: Google Benchmark's CSV reporter aborts when a later benchmark adds a
# counter (BM_WriteLut's bytes) that the earlier rows of the file do not have.
run_bench "$TMP/write.csv" '^BM_WriteLut' >&2
end_section library
# One and two devices alternate, one bake each per round, so that a slow spell of this shared
# machine hits both alike: sequential blocks of five made the one-device median drift by up to 20 %
# between blocks minutes apart (a 116 % "efficiency" that was noise).
ROUNDS=${HEAVY_ROUNDS:-5}
log "bench_bake: BM_HeavyBake $HEAVY, $ROUNDS rounds of one bake on POCL_DEVICES=basic, then one on \"basic basic\""
begin_section
for ((r = 0; r < ROUNDS; ++r)); do
  run_bench "$TMP/heavy1-$r.csv" '^BM_HeavyBake' SPARKLE_BENCH_HEAVY_REPS=1 POCL_DEVICES=basic POCL_MAX_PTHREAD_COUNT=1 >&2
  run_bench "$TMP/heavy2-$r.csv" '^BM_HeavyBake' SPARKLE_BENCH_HEAVY_REPS=1 "POCL_DEVICES=basic basic" POCL_MAX_PTHREAD_COUNT=1 >&2
done
end_section heavy

ms_to_s() { awk -v v="$1" 'BEGIN { printf "%.3f", v / 1000 }'; }
num() { awk -v v="$1" "BEGIN { printf \"$2\", v }"; }
minus() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.3f", a - b }'; }
DB_MED=$(ms_to_s "$(field "$TMP/default.csv" BM_DefaultBake_median real_time)")
DB_MIN=$(ms_to_s "$(field "$TMP/default.csv" BM_DefaultBake_min real_time)")
DB_MAX=$(ms_to_s "$(field "$TMP/default.csv" BM_DefaultBake_max real_time)")
DB_PARTS=""
for c in setup_s build_s compute_s other_s write_s; do
  DB_PARTS+="${c%_s} $(num "$(field "$TMP/default.csv" BM_DefaultBake_median $c)" %.3f), "
done
ST_MED=$(num "$(field "$TMP/default.csv" BM_ShapeTable_median real_time)" %.1f)
ST_MIN=$(num "$(field "$TMP/default.csv" BM_ShapeTable_min real_time)" %.1f)
ST_MAX=$(num "$(field "$TMP/default.csv" BM_ShapeTable_max real_time)" %.1f)
WRITE_LINES=""
for k in 0 1 2 3; do
  name=$(echo "zip zips rle none" | cut -d' ' -f$((k + 1)))
  WRITE_LINES+="| $name | $(num "$(field "$TMP/write.csv" "BM_WriteLut/${k}_median" real_time)" %.1f) ms | $(num "$(field "$TMP/write.csv" "BM_WriteLut/${k}_min" real_time)" %.1f)..$(num "$(field "$TMP/write.csv" "BM_WriteLut/${k}_max" real_time)" %.1f) ms | $(num "$(field "$TMP/write.csv" "BM_WriteLut/${k}_median" bytes)" %.0f) |
"
done

# run_field FILE COLUMN: COLUMN of the single run's row (no aggregates with one repetition).
run_field() {
  awk -F, -v col="$2" '
    $1 == "name" { for (i = 1; i <= NF; ++i) { h = $i; gsub(/"/, "", h); c[h] = i }; header = 1; next }
    header { if (col in c && $(c[col]) != "") print $(c[col]); else print "nan"; exit }' "$1"
}
: >"$TMP/ratios.txt"
for k in 1 2; do
  : >"$TMP/h$k.txt"
  : >"$TMP/c$k.txt"
  for ((r = 0; r < ROUNDS; ++r)); do
    ms_to_s "$(run_field "$TMP/heavy$k-$r.csv" real_time)" >>"$TMP/h$k.txt"; echo >>"$TMP/h$k.txt"
    num "$(run_field "$TMP/heavy$k-$r.csv" compute_s)" %.3f >>"$TMP/c$k.txt"; echo >>"$TMP/c$k.txt"
  done
  read -r "H${k}_MEDIAN" "H${k}_MIN" "H${k}_MAX" < <(stats <"$TMP/h$k.txt")
  read -r "C${k}_MEDIAN" "C${k}_MIN" "C${k}_MAX" < <(stats <"$TMP/c$k.txt")
  f=$TMP/heavy$k-$((ROUNDS - 1)).csv
  parts="last round: "
  for c in setup_s build_s compute_s other_s; do
    parts+="${c%_s} $(num "$(run_field "$f" $c)" %.3f), "
  done
  for ((d = 0; d < k; ++d)); do
    parts+="device $d: share $(num "$(run_field "$f" share_d$d)" %.3f)"
    parts+=" chunks $(num "$(run_field "$f" chunks_d$d)" %.0f)"
    parts+=" busy $(num "$(run_field "$f" busy_d$d)" %.3f) s, "
  done
  declare "H${k}_PARTS=${parts%, }"
done
paste -d' ' "$TMP/h1.txt" "$TMP/h2.txt" | awk '{ printf "%.4f\n", $1 / $2 }' >"$TMP/ratios.txt"
paste -d' ' "$TMP/c1.txt" "$TMP/c2.txt" | awk '{ printf "%.4f\n", $1 / $2 }' >"$TMP/cratios.txt"
H1_LIST=$(tr '\n' ' ' <"$TMP/h1.txt")
H2_LIST=$(tr '\n' ' ' <"$TMP/h2.txt")
# Speed-up T1/T2 per round (the pair ran back to back); its median, and the spread over rounds.
read -r SPEEDUP SPEEDUP_LO SPEEDUP_HI < <(stats <"$TMP/ratios.txt")
read -r CSPEEDUP CSPEEDUP_LO CSPEEDUP_HI < <(stats <"$TMP/cratios.txt")
pct() { awk -v v="$1" -v f="${2:-%.1f}" 'BEGIN { printf f, v * 50 }'; }
EFF=$(pct "$SPEEDUP"); EFF_LO=$(pct "$SPEEDUP_LO"); EFF_HI=$(pct "$SPEEDUP_HI")
EFF_RAW=$(pct "$SPEEDUP" %.4f)  # the verdicts compare unrounded values
CEFF=$(pct "$CSPEEDUP"); CEFF_LO=$(pct "$CSPEEDUP_LO"); CEFF_HI=$(pct "$CSPEEDUP_HI")
CEFF_RAW=$(pct "$CSPEEDUP" %.4f)

# ---- 4. CLI heavy bake on two devices --------------------------------------------------------
CLI_HEAVY="(skipped: SKIP_CLI_HEAVY=1)"
if [[ ${SKIP_CLI_HEAVY:-0} != 1 ]]; then
  log "CLI heavy bake $HEAVY_CLI on POCL_DEVICES=\"basic basic\" (writes a LUT of $(awk -v a="$H_TH" -v b="$H_TD" -v c="$H_PD" -v d="$H_LV" 'BEGIN { printf "%.2f", a * b * c * d * 33 * 4 / 1e9 }') GB)"
  begin_section
  t=$(POCL_CACHE_DIR=$WARM_CACHE SPARKLE_CACHE_DIR=$WARM_CACHE/sparkle POCL_DEVICES="basic basic" POCL_MAX_PTHREAD_COUNT=1 \
        wall "$SPARKLE" bake "${HEAVY_OPTS[@]}" -o "$TMP/heavy.exr")
  end_section cliheavy
  CLI_HEAVY="wall $t s (other processes used ${OTHERS[cliheavy]} % of the CPUs meanwhile)"$'\n'$(grep -E '^(time:|device )' "$TMP/last.out" || true)
  rm -f "$TMP/heavy.exr"
fi

# ---- 4b. The OpenCL bake against the same maths on the host (OpenMP) -------------------------------
log "cpu_baseline: $HEAVY, ${BASELINE_ROUNDS:-3} alternating rounds of the OpenCL bake and the OpenMP port (float, double)"
begin_section
POCL_CACHE_DIR=$WARM_CACHE SPARKLE_CACHE_DIR=$WARM_CACHE/sparkle "$BUILD/benchmarks/cpu_baseline" "$HEAVY" \
  "${BASELINE_ROUNDS:-3}" >"$TMP/baseline.md" 2>"$TMP/baseline.err" || { cat "$TMP/baseline.err" >&2; exit 1; }
end_section baseline
BASELINE=$(cat "$TMP/baseline.md")

# ---- 5. Speed against accuracy ---------------------------------------------------------------
SPEED_ACCURACY="(skipped: SKIP_SPEED_ACCURACY=1)"
OTHERS[accuracy]=n/a
if [[ ${SKIP_SPEED_ACCURACY:-0} != 1 ]]; then
  log "speed against accuracy: whole CLI bakes at many settings, each timed ${RUNS:-5} times and checked"
  begin_section
  POCL_CACHE_DIR=$WARM_CACHE SPARKLE_CACHE_DIR=$WARM_CACHE/sparkle /usr/bin/python3 "$ROOT/benchmarks/speed_accuracy.py" \
    "$SPARKLE" "$RESULTS" >&2
  end_section accuracy
  SPEED_ACCURACY="[speed_accuracy.md](speed_accuracy.md): $(($(wc -l <"$RESULTS/speed_accuracy.csv") - 1)) settings (other processes used ${OTHERS[accuracy]} % of the CPUs meanwhile)"
fi

# ---- 6. A 1920 x 1080 frame through the reference consumer ------------------------------------
log "sparkle render, default scene at 1920 x 1080, $N runs"
POCL_CACHE_DIR=$WARM_CACHE SPARKLE_CACHE_DIR=$WARM_CACHE/sparkle "$SPARKLE" bake -q -o "$TMP/render-lut.exr"
begin_section
: >"$TMP/render.txt"
: >"$TMP/render-cli.txt"
for ((i = 0; i < N; ++i)); do
  wall "$SPARKLE" render "$TMP/render-lut.exr" --json --width 1920 --height 1080 -o "$TMP/frame.exr" >>"$TMP/render-cli.txt"
  sed -n 's/.*"render_s": *\([0-9.eE+-]*\).*/\1/p' "$TMP/last.out" >>"$TMP/render.txt"
done
end_section render
read -r RENDER_MED RENDER_MIN RENDER_MAX < <(stats <"$TMP/render.txt")
read -r RCLI_MED RCLI_MIN RCLI_MAX < <(stats <"$TMP/render-cli.txt")
# The frame's sparkle shading alone: the GLSL pass (headless EGL) and the consumer, alternating.
log "glsl_frame: the 1920 x 1080 frame's sparkle shading, GLSL and consumer, $N runs each"
begin_section
POCL_CACHE_DIR=$WARM_CACHE SPARKLE_CACHE_DIR=$WARM_CACHE/sparkle "$BUILD/benchmarks/glsl_frame" \
  "$ROOT/shaders/sparkle_lut.glsl" "$N" >"$TMP/glsl.txt" 2>"$TMP/glsl.err" || { cat "$TMP/glsl.err" >&2; exit 1; }
end_section glsl
glsl_field() { awk -F'|' -v k="$1" -v c="$2" '$1 == k { print $c }' "$TMP/glsl.txt"; }
LOAD_AFTER=$(cut -d' ' -f1-3 /proc/loadavg)

# ---- Summary ---------------------------------------------------------------------------------
# disturbed KEY...: a warning when other processes used more than 10 % of the CPUs in a section.
disturbed() {
  local k worst=0
  for k in "$@"; do [[ ${OTHERS[$k]} =~ ^[0-9]+$ ]] && ((OTHERS[$k] > worst)) && worst=${OTHERS[$k]}; done
  ((worst <= 10)) || echo " (disturbed: other processes used up to $worst % of the CPUs meanwhile; rerun on a quiet machine)"
}
verdict() {
  awk -v v="$1" -v t="$2" -v op="$3" 'BEGIN {
    if (v !~ /^[0-9.]+$/) { print "UNKNOWN (no number)"; exit }
    ok = op == "<" ? v + 0 < t + 0 : (op == "<=" ? v + 0 <= t + 0 : v + 0 >= t + 0); print ok ? "MET" : "NOT MET" }'
}
MODEL=$(lscpu | sed -n 's/^Model name:[[:space:]]*//p' | head -1)
CPUS=$(lscpu | sed -n 's/^CPU(s):[[:space:]]*//p' | head -1)
CORES=$(lscpu | awk -F: '/^Core\(s\) per socket/ { c = $2 } /^Socket\(s\)/ { s = $2 } END { printf "%d", c * (s ? s : 1) }')
POCL=$(clinfo 2>/dev/null | sed -n 's/^[[:space:]]*Platform Version[[:space:]]*//p' | grep -i pocl | head -1 || true)
[[ -n $POCL ]] || POCL=$("$SPARKLE" devices 2>/dev/null | sed -n 's/.*driver /driver /p' | head -1)
COMMIT=$(git -C "$ROOT" rev-parse --short HEAD 2>/dev/null || echo unknown)
[[ -z $(git -C "$ROOT" status --porcelain 2>/dev/null) ]] || COMMIT+=" (working tree has uncommitted changes)"
COLD_LIST=$(tr '\n' ' ' <"$TMP/cold.txt")
WARM_LIST=$(tr '\n' ' ' <"$TMP/warm.txt")
PAINT_LIST=$(tr '\n' ' ' <"$TMP/paint.txt")

SUMMARY=$(cat <<EOF
# sparkle benchmarks

- date: $(date -u '+%Y-%m-%d %H:%M:%S UTC')
- commit: $COMMIT
- machine: $MODEL; lscpu: $CPUS CPUs, $CORES cores; nproc $(nproc)
- OpenCL: $POCL (ICD vendors: $OCL_ICD_VENDORS)
- load average (1, 5, 15 min): before $LOAD_BEFORE, after $LOAD_AFTER
- CPU time other processes used meanwhile (% of all $(nproc) CPUs; 0 is a quiet machine, $((100 / $(nproc))) a whole core taken): CLI cold ${OTHERS[cold]} %, CLI new paint ${OTHERS[paint]} %, CLI warm ${OTHERS[warm]} %, library ${OTHERS[library]} %, heavy rounds ${OTHERS[heavy]} %

## Default bake through the CLI (\`sparkle bake -q -o FILE\`, the work of \`make bake\`), $N runs each

| caches | median | min | max |
|---|---|---|---|
| cold (fresh POCL_CACHE_DIR and SPARKLE_CACHE_DIR) | $COLD_MED s | $COLD_MIN s | $COLD_MAX s |
| a new paint (kernels warm, SPARKLE_CACHE_DIR=none: the visible fractions simulated) | $PAINT_MED s | $PAINT_MIN s | $PAINT_MAX s |
| warm (the same folders again) | $WARM_MED s | $WARM_MIN s | $WARM_MAX s |

cold runs: $COLD_LIST s; new-paint runs: $PAINT_LIST s; warm runs: $WARM_LIST s.
One warm run's own report (POCL_DEVICES=${POCL_DEVICES:-unset}):

\`\`\`
$WARM_BREAKDOWN
\`\`\`

Target: default bake under 1 s with warm caches: **$(verdict "$WARM_MED" 1 "<")** (median $WARM_MED s, max $WARM_MAX s)$(disturbed warm).
Target of issue 13, the default bake <= 0.1 s warm through the CLI: **$(verdict "$WARM_MED" 0.1 "<=")** (median $WARM_MED s).

## Library (bench_bake, 5 repetitions, warm kernel cache)

- BM_DefaultBake (bake() + write_lut, no process start): median $DB_MED s (min $DB_MIN, max $DB_MAX); median parts: ${DB_PARTS%, } s
- BM_ShapeTable (prepare_bake of the default): median $ST_MED ms (min $ST_MIN, max $ST_MAX)

BM_WriteLut: write_lut of the default LUT per \`--compression\` codec, 5 repetitions:

| codec | median | min..max | bytes |
|---|---|---|---|
${WRITE_LINES%
}

## Two equal devices: BM_HeavyBake $HEAVY (compute only), POCL_MAX_PTHREAD_COUNT=1, $ROUNDS alternating rounds

| POCL_DEVICES | median | min | max | compute_s median (min..max) | outside kernels (median) |
|---|---|---|---|---|---|
| basic | $H1_MEDIAN s | $H1_MIN s | $H1_MAX s | $C1_MEDIAN ($C1_MIN..$C1_MAX) | $(minus "$H1_MEDIAN" "$C1_MEDIAN") s |
| basic basic | $H2_MEDIAN s | $H2_MIN s | $H2_MAX s | $C2_MEDIAN ($C2_MIN..$C2_MAX) | $(minus "$H2_MEDIAN" "$C2_MEDIAN") s |

- basic, per round: $H1_LIST s; $H1_PARTS
- basic basic, per round: $H2_LIST s; $H2_PARTS
- whole bake(): speed-up T1/T2 per round, median $SPEEDUP (spread over rounds $SPEEDUP_LO..$SPEEDUP_HI), parallel efficiency **$EFF %** (spread $EFF_LO..$EFF_HI %)
- kernels only (compute_s): speed-up median $CSPEEDUP, efficiency $CEFF % (spread $CEFF_LO..$CEFF_HI %)

Target: parallel efficiency >= 90 % with 2 equal basic devices: **$(verdict "$EFF_RAW" 90 ">=")** (whole bake), **$(verdict "$CEFF_RAW" 90 ">=")** (kernels only)$(disturbed heavy).

## CLI heavy bake $HEAVY_CLI on POCL_DEVICES="basic basic"

\`\`\`
$CLI_HEAVY
\`\`\`

## The OpenCL bake against the same maths on the host (\`cpu_baseline\`; other processes used ${OTHERS[baseline]} % of the CPUs meanwhile)

$BASELINE

## Speed against accuracy

$SPEED_ACCURACY

## A 1920 x 1080 frame (\`sparkle render\`, the default scene, the reference consumer on $(nproc) CPUs), $N runs

| what | median | min | max |
|---|---|---|---|
| the render (every pixel: intersection, footprint, lookup and draw) | $RENDER_MED s | $RENDER_MIN s | $RENDER_MAX s |
| the whole command (reading the LUT, the render, the EXR and the PNG written) | $RCLI_MED s | $RCLI_MIN s | $RCLI_MAX s |

Other processes used ${OTHERS[render]} % of the CPUs meanwhile.

The frame's sparkle shading alone ($(glsl_field pixels 2) lit object pixels, the inputs from the reference renderer; \`glsl_frame\`, $N alternating runs; other processes used ${OTHERS[glsl]} % of the CPUs meanwhile):

| path | median | min | max |
|---|---|---|---|
| shaders/sparkle_lut.glsl, a fragment pass (draw to glFinish) on $(glsl_field renderer 2) | $(glsl_field glsl 2) s | $(glsl_field glsl 3) s | $(glsl_field glsl 4) s |
| the reference consumer (LutSampler::shade, double) on $(nproc) threads | $(glsl_field consumer 2) s | $(glsl_field consumer 3) s | $(glsl_field consumer 4) s |
EOF
)
echo
echo "$SUMMARY"
echo "$SUMMARY" >"$RESULTS/latest.md"
echo >&2
log "written to ${RESULTS#$ROOT/}/latest.md"
