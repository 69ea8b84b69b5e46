# The report of the GPU machine's RQ2 runs (one H100 + its 16 cores; the CPU runs' recipe, MuJoCo C physics):
#   bash docs/results/rq2_visual_zt_gpu/report_command.sh
G=docs/results/rq2_visual_zt_gpu
args=""
for s in 0 1 2 3; do args="$args --run oracle-zt=$G/oracle_s$s --run irr-decision-gate-zt=$G/irr-decision-gate_s$s"; done
for s in 0 1 2; do
  args="$args --run irr-decision-zt=$G/irr-decision_s$s --run irr-calibrated-gate-zt=$G/irr-calibrated-gate_s$s"
  args="$args --run vip-zt=$G/vip_s$s --run irr-graded-gate-zt=$G/irr-graded-gate_s$s"
done
irr-jax report $args --out $G --overwrite  # regenerates the committed report
