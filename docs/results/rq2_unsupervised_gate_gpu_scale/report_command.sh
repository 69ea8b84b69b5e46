# The report of the 2026-12-22 GPU-scale RQ2 runs (one H100 + its 16 cores; the recipe of
# ../rq2_visual_zt_gpu_scale: 150 epochs = 960 k env steps a run, a 1 M-transition buffer, validation every 25 epochs,
# MuJoCo C physics): bash docs/results/rq2_unsupervised_gate_gpu_scale/report_command.sh
G=docs/results/rq2_unsupervised_gate_gpu_scale
args="--run oracle-zt=$G/oracle_s0"
for s in 0 1 2; do args="$args --run irr-unsupervised-gate-zt=$G/irr-unsupervised-gate_s$s"; done
irr-jax report $args --out $G --overwrite  # regenerates the committed report
