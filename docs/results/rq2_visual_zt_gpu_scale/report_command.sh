# The report of the GPU-scale RQ2 runs (one H100 + its 16 cores; the CPU recipe but 150 epochs = 960 k env steps a run,
# a 1 M-transition buffer, validation every 25 epochs; MuJoCo C physics): bash docs/results/rq2_visual_zt_gpu_scale/report_command.sh
G=docs/results/rq2_visual_zt_gpu_scale
args=""
for s in 0 1 2; do
  args="$args --run oracle-zt=$G/oracle_s$s --run irr-decision-gate-zt=$G/irr-decision-gate_s$s --run vip-zt=$G/vip_s$s"
done
args="$args --run irr-decision-zt=$G/irr-decision_s0 --run irr-calibrated-gate-zt=$G/irr-calibrated-gate_s0"
irr-jax report $args --out $G --overwrite  # regenerates the committed report
