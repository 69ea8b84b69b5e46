#!/usr/bin/env bash
# RQ2 over the visual pi_0 with EXPORTABLE residual inputs (z_t from pi_0's own encoder pass, grid2x2 pooling,
# p_t, task, clock, a0), the same learner recipe as docs/results/rq2_visual_seeds_cpu/ (privileged inputs), 128 k
# env steps each. What ran on 2026-12-18, on the 2-core CPU (3-5 processes at a time):
#   oracle seeds 0 and 1; positive-only IRR y-hat (no gate) seeds 0 and 1; positive-only IRR y-hat with the
#   gripper gate, seed 0; calibrated IRR y-hat with the gate (200 labels), seed 0.
# The third seeds of the oracle and the ungated IRR gave their CPU time to the gated runs and the VIP encoder.
set -u
. .venv/bin/activate
common="--base visual --base-checkpoint assets/policies/visual_pi0_dagger --envs 64 --batch 256 --utd 8 \
  --hidden 128,128 --warmup 2000 --init-alpha 0.01 --bound-translation 0.002 --bound-rotation 0 --init-log-std -3 \
  --epochs 20 --eval-every 10 --final-seeds 0 --no-replay-ckpt --buffer 131072 \
  --features image --feature-pooling grid2x2 --phi assets/policies/visual_pi0_dagger"
# the banks: the 2026-12-18 (no gate), the gated one, and the gated one with eta calibrated on pi_0's attempts
irr-jax bank --data assets/demos/pi0_windows --policy assets/policies/visual_pi0_dagger --pooling grid4x4 \
  --eta-leave-out episode --out runs/banks/dagger_g4
irr-jax bank --data assets/demos/pi0_windows --policy assets/policies/visual_pi0_dagger --pooling grid4x4 \
  --eta-leave-out episode --proprio-gate gripper.width --out runs/banks/dagger_g4_gate
irr-jax calibrate --policy assets/policies/visual_pi0_dagger --bank runs/banks/dagger_g4_gate --base visual \
  --base-checkpoint assets/policies/visual_pi0_dagger --sampled 200 --seed 1 \
  --calibrate runs/banks/dagger_g4_gate_cal --target-sensitivity 0.9 --gallery runs/rq2v_cal_gate/dev_gallery.png \
  --out runs/rq2v_cal_gate/agreement_dev200.json
run() {  # run NAME REWARD SEED [BANK]
  irr-jax train $common ${4:+--bank "$4"} --seed "$3" --reward "$2" --out "runs/rq2v_zt/$1_s$3" \
    > "logs/rq2v_zt_$1_s$3.log" 2>&1
}
run irr-decision irr-decision 0 runs/banks/dagger_g4 & run oracle oracle 0 & run irr-decision irr-decision 1 runs/banks/dagger_g4 &
run irr-calibrated-gate irr-calibrated 0 runs/banks/dagger_g4_gate_cal &
wait
run oracle oracle 1 & run irr-decision-gate irr-decision 0 runs/banks/dagger_g4_gate &
wait
# 2026-12-21 (2026-12-21), 4 processes at a time: the gated positive-only IRR's seeds 1 and 2 (the headline
# condition), the oracle's third seed, and the VIP reward (condition 4, the encoder of assets/external/vip_dart,
# trained on pi_0's DART demos with irr-jax train-vip; not derived from pi_0).
run irr-decision-gate irr-decision 1 runs/banks/dagger_g4_gate & run irr-decision-gate irr-decision 2 runs/banks/dagger_g4_gate &
run oracle oracle 2 &
irr-jax train $common --seed 0 --reward vip --vip assets/external/vip_dart --out runs/rq2v_zt/vip_s0 \
  > logs/rq2v_zt_vip_s0.log 2>&1 &
wait
# Then (4 processes): a second seed of the calibrated gated IRR and of VIP, and the reward-hacking check: IRR's
# agreement on the attempts of two trained combined controllers (a gated-IRR one and an oracle one), on the same 200
# sampled layouts (seed 1) as pi_0's own labelled attempts above. The calibrated bank is rebuilt without rollouts
# from the committed calibration report (its eta, 0.694, on the gated bank: what --calibrate writes):
python - <<'PY'
import json, shutil
from irr_jax.rewards import ReferenceBank
rep = "docs/results/rq2_visual_zt_cpu/bank_dagger_g4_gate_cal.report.json"
ReferenceBank.load("runs/banks/dagger_g4_gate").with_eta([json.load(open(rep))["calibrated"]["eta"]]).save(
    "runs/banks/dagger_g4_gate_cal")
shutil.copy(rep, "runs/banks/dagger_g4_gate_cal.report.json")
PY
run irr-calibrated-gate irr-calibrated 1 runs/banks/dagger_g4_gate_cal &
irr-jax train $common --seed 1 --reward vip --vip assets/external/vip_dart --out runs/rq2v_zt/vip_s1 \
  > logs/rq2v_zt_vip_s1.log 2>&1 &
for r in irr-decision-gate_s1 oracle_s2; do
  irr-jax calibrate --policy assets/policies/visual_pi0_dagger --bank runs/banks/dagger_g4_gate \
    --residual runs/rq2v_zt/$r/ckpt --sampled 200 --seed 1 --gallery runs/rq2v_hack/${r}_gallery.png \
    --out runs/rq2v_hack/${r}_agreement200.json > logs/rq2v_hack_$r.log 2>&1 &
done
wait
# And eq. 5's graded score as r_T (the seed's strict positive-only condition 3 read literally), with the gate, seed 0:
run irr-graded-gate irr 0 runs/banks/dagger_g4_gate
# Last, alone beside CI: the calibrated gated IRR's seed 2
run irr-calibrated-gate irr-calibrated 2 runs/banks/dagger_g4_gate_cal
# 2026-12-21 (2026-12-21), 2 processes: the third seeds of the ungated positive-only IRR y-hat and of VIP.
run irr-decision irr-decision 2 runs/banks/dagger_g4 &
irr-jax train $common --seed 2 --reward vip --vip assets/external/vip_dart --out runs/rq2v_zt/vip_s2 \
  > logs/rq2v_zt_vip_s2.log 2>&1 &
wait
# 2026-12-22 (2026-12-22), 2 processes: y-hat with the gate and the unsupervised eta (Otsu over pi_0's own
# unlabelled attempts on 100 sampled training layouts; 0 labels; docs/results/eta_unsupervised/), seeds 0 and 1.
irr-jax calibrate --policy assets/policies/visual_pi0_dagger --bank runs/banks/dagger_g4_gate --base visual \
  --sampled 100 --seed 0 --calibrate runs/banks/dagger_g4_gate_otsu --eta-rule unsupervised \
  --out runs/agreement/pi0_gate_otsu_sampled100.json
run irr-unsupervised-gate irr-calibrated 0 runs/banks/dagger_g4_gate_otsu &
run irr-unsupervised-gate irr-calibrated 1 runs/banks/dagger_g4_gate_otsu &
wait
