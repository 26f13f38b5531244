# The mirror images of docs/RESULTS.md ("Mirror images"), each scored on the mirror task.
# The last two take the update-800 snapshots of fast-profile/fast-long/turn_cw-s0 and -s1
# (RUN/policies/000800.msgpack of those runs; the snapshots are not kept in the tree).
set -x
ev() { /usr/bin/time -v .venv/bin/python -m a1_brax.eval "$@"; }
out=experiments/results/mirror
ev --checkpoint policies/turn_cw.msgpack --mirror --task turn_ccw --episodes 100 --engine both --compare-paper --out $out/shipped_turn_cw-mirrored
ev --checkpoint policies/turn_ccw.msgpack --mirror --task turn_cw --episodes 100 --engine both --compare-paper --out $out/shipped_turn_ccw-mirrored
ev --checkpoint "${TURN_CW_S0:?the update-800 snapshot of fast-long turn_cw seed 0}" --mirror --task turn_ccw --episodes 100 --engine mjx --compare-paper --out $out/turn_cw_n800-mirrored
ev --checkpoint "${TURN_CW_S1:?the update-800 snapshot of fast-long turn_cw seed 1}" --mirror --task turn_ccw --episodes 100 --engine mjx --compare-paper --out $out/turn_cw_s1n800-mirrored
