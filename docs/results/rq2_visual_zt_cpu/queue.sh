#!/usr/bin/env bash
# RQ2 over the visual pi_0 with EXPORTABLE residual inputs (z_t from pi_0's own encoder pass, grid2x2 pooling,
# p_t, task, clock, a0): the oracle and positive-only IRR y-hat, learner seeds 0-2, 128 k env steps each, the same
# learner recipe as docs/results/rq2_visual_seeds_cpu/ (privileged inputs). Three runs at a time on the 2 cores.
set -u
. .venv/bin/activate
common="--base visual --base-checkpoint assets/policies/visual_pi0_dagger --envs 64 --batch 256 --utd 8 \
  --hidden 128,128 --warmup 2000 --init-alpha 0.01 --bound-translation 0.002 --bound-rotation 0 --init-log-std -3 \
  --epochs 20 --eval-every 10 --final-seeds 0 --no-replay-ckpt --buffer 131072 \
  --features image --feature-pooling grid2x2 --phi assets/policies/visual_pi0_dagger"
run() {  # run REWARD SEED
  local extra=""
  [ "$1" = irr-decision ] && extra="--bank runs/banks/dagger_g4"
  irr-jax train $common $extra --seed "$2" --reward "$1" --out "runs/rq2v_zt/$1_s$2" > "logs/rq2v_zt_$1_s$2.log" 2>&1
}
export -f run; export common
printf "%s\n" "irr-decision 0" "oracle 0" "irr-decision 1" "oracle 1" "irr-decision 2" "oracle 2" \
  | xargs -P 3 -L 1 bash -c 'run $0 $1'
# condition 5, calibrated IRR: the gripper-gated bank (irr-jax bank ... --proprio-gate gripper.width --out
# runs/banks/dagger_g4_gate), eta calibrated to 90 % sensitivity on pi_0's 200 labelled attempts (irr-jax calibrate
# --base visual --bank runs/banks/dagger_g4_gate --sampled 200 --seed 1 --calibrate runs/banks/dagger_g4_gate_cal),
# run beside the queue above:
#   irr-jax train $common --bank runs/banks/dagger_g4_gate_cal --seed 0 --reward irr-calibrated \
#     --out runs/rq2v_zt/irr-calibrated-gate_s0
