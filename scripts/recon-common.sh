# Sourced by scripts/recon-sweep and scripts/recon-seeds: one simulated
# configuration, triangulated from keypoints alone and evaluated.
#
# recon_evaluate DIR SIGMA_PX SIM_ARG...: unless DIR/eval.json exists,
# simulates DIR/session with the given `seereach sim` arguments (no depth,
# no masks: the triangulation below does not use them), triangulates it with
# --sigma-px SIGMA_PX --occluded-sigma-scale 1 --no-depth-fusion and writes
# DIR/eval.json. Uses $SEEREACH and $THREADS; the array TRIANGULATE_ARGS
# (optional) adds triangulate options.
recon_evaluate() {
  local dir=$1 sigma=$2
  shift 2
  [ ! -f "$dir/eval.json" ] || return 0
  rm -rf "$dir"
  mkdir -p "$dir"
  "$SEEREACH" sim "$@" --no-depth --no-masks --threads "$THREADS" --log-level warn --out "$dir/session" \
    >"$dir/sim.log" 2>&1
  local status=0
  "$SEEREACH" triangulate "$dir/session" --out "$dir/recon" --sigma-px "$sigma" --occluded-sigma-scale 1 \
    --no-depth-fusion --threads "$THREADS" --no-progress --log-level warn ${TRIANGULATE_ARGS[@]+"${TRIANGULATE_ARGS[@]}"} \
    >"$dir/triangulate.log" 2>&1 ||
    status=$?
  # Exit 3: some tracks were rejected (rejects.json); the rest is written.
  if [ "$status" -ne 0 ] && [ "$status" -ne 3 ]; then
    echo "$(basename "$0"): triangulate failed ($status) for $dir, see $dir/triangulate.log" >&2
    exit 1
  fi
  "$SEEREACH" evaluate "$dir/session" --recon "$dir/recon" --json "$dir/eval.tmp.json" >/dev/null
  mv "$dir/eval.tmp.json" "$dir/eval.json"
}
