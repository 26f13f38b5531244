set -x
ev() { /usr/bin/time -v .venv/bin/python -m a1_brax.eval "$@"; }
ev --checkpoint policies/turn_cw.msgpack --mirror --task turn_ccw --episodes 100 --engine both --compare-paper --out experiments/results/cpu-20261218g/mirror/shipped_turn_cw-mirrored
ev --checkpoint policies/turn_ccw.msgpack --mirror --task turn_cw --episodes 100 --engine both --compare-paper --out experiments/results/cpu-20261218g/mirror/shipped_turn_ccw-mirrored
ev --checkpoint experiments/results/h100-20261218/turn_cw_n800-fast/policies/000800.msgpack --mirror --task turn_ccw --episodes 100 --engine mjx --compare-paper --out experiments/results/cpu-20261218g/mirror/turn_cw_n800-mirrored
ev --checkpoint experiments/results/h100-20261218/turn_cw_s1n800-fast/policies/000800.msgpack --mirror --task turn_ccw --episodes 100 --engine mjx --compare-paper --out experiments/results/cpu-20261218g/mirror/turn_cw_s1n800-mirrored
