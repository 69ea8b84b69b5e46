R=docs/results/rq2_visual_seeds_cpu; Z=docs/results/rq2_visual_zt_cpu
args="--run oracle=$R/oracle_s0 --run oracle=$R/oracle_s1 --run oracle=$R/oracle_s2 \
 --run irr-decision=$R/irr-decision_s0 --run irr-decision=$R/irr-decision_s1 --run irr-decision=$R/irr-decision_s2 \
 --run oracle-zt=$Z/oracle_s0 --run oracle-zt=$Z/oracle_s1 --run oracle-zt=$Z/oracle_s2 \
 --run irr-decision-zt=$Z/irr-decision_s0 --run irr-decision-zt=$Z/irr-decision_s1 --run irr-decision-zt=$Z/irr-decision_s2 \
 --run irr-decision-gate-zt=$Z/irr-decision-gate_s0 --run irr-decision-gate-zt=$Z/irr-decision-gate_s1 \
 --run irr-decision-gate-zt=$Z/irr-decision-gate_s2"
Z=docs/results/rq2_visual_zt_cpu
EXTRA=${EXTRA-"irr-calibrated-gate-zt=$Z/irr-calibrated-gate_s0 irr-calibrated-gate-zt=$Z/irr-calibrated-gate_s1 \
 irr-calibrated-gate-zt=$Z/irr-calibrated-gate_s2 vip-zt=$Z/vip_s0 vip-zt=$Z/vip_s1 vip-zt=$Z/vip_s2 irr-graded-gate-zt=$Z/irr-graded-gate_s0 \
 irr-unsupervised-gate-zt=$Z/irr-unsupervised-gate_s0 irr-unsupervised-gate-zt=$Z/irr-unsupervised-gate_s1"}
for extra in $EXTRA; do args="$args --run $extra"; done
irr-jax report $args --out $Z --overwrite  # regenerates the committed report
