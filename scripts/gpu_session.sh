#!/usr/bin/env bash
# The owed GPU measurements, in a few device calls (each phase fits one 10-minute call).
#   bash scripts/gpu_session.sh bench    # env, render, reward, encoder benchmarks
#   bash scripts/gpu_session.sh learn    # learner speed, a training run, brax SAC side by side
#   bash scripts/gpu_session.sh mini     # a short budget: reward, render and env headline numbers only
#   bash scripts/gpu_session.sh speed    # learner speed, brax SAC, env speed (no training run)
#   bash scripts/gpu_session.sh pi0      # the visual pi_0's targets: collect 245 demos, train, 50-layout evaluations
#   bash scripts/gpu_session.sh backbone # issue 42: pretrain the backbone (runs/bb, kept while warm), its probes
#   bash scripts/gpu_session.sh pi0bb    # issue 42: pi_0 from the 245 demos alone on the backbone and, beside it,
#                                        # from random init (the control), both evaluated on validation100 + eval200
#   RQ2V_RUNS="oracle:0 irr-decision-gate:0 vip:0" RQ2V_PARALLEL=3 bash scripts/gpu_session.sh rq2v   # issue 16
#   bash scripts/gpu_session.sh wheels     # install carried wheel folders only (.whl_arrow, then .whl_av: past one carry)
#   bash scripts/gpu_session.sh nearmiss                               # issue 15's benchmark on the GPU machine
#   CURVE_COUNTS=25,50,100 bash scripts/gpu_session.sh dagger_curve   # issue 14's data-efficiency curve (DAgger recipe)
#   bash scripts/gpu_session.sh scaling   # issue 18, on nvidia-h100-x2 or larger: scaling efficiency, jax.distributed
#   TRAIN_ENVS=1024 TRAIN_UTD=4 TRAIN_BUDGET=420 bash scripts/gpu_session.sh train   # the residual training run alone
# Expects the wheels from ../shared/device/prepare-wheels.sh in .whl and the GL loaders in .gl (carried).
# Every result lands in $OUT/results.tgz as JSON plus the log of each step; a step past its time limit is cut, not fatal.
set -u
# The device tool returns only a few files from $OUT: every step writes to a scratch directory, packed into
# $OUT/results.tgz (checkpoints and weights left out) on any exit, a step cut by a time limit included.
RESULTS=${OUT:-runs/gpu}
mkdir -p "$RESULTS"
OUT=$(mktemp -d)
trap 'tar czf "$RESULTS/results.tgz" -C "$OUT" --exclude=ckpt --exclude="*.safetensors" . ; cp "$OUT/steps.txt" "$RESULTS/" 2>/dev/null' EXIT
if ls .gl/*.deb >/dev/null 2>&1; then for f in .gl/*.deb; do dpkg -x "$f" /; done; ldconfig; fi
# every carried wheel folder (.whl, .whl_*) goes into .site, which stays on a warm machine between calls. Wheels past
# one call's 64 MiB carry (the tree takes 36 MB of it) come in pieces over several warm calls (scripts/split_wheels.py:
# NAME.whl.part-K-of-N in .whl_p1, .whl_p2, ..., kept there between calls); a wheel is joined into .whl_joined once all
# its parts are here, its sha256 checked
for first in .whl_*/*.whl.part-1-of-*; do
  [ -e "$first" ] || continue
  base=${first##*/}; name=${base%.part-1-of-*}; n=${base##*-of-}
  [ -f ".whl_joined/$name" ] && continue
  parts=()
  for k in $(seq 1 "$n"); do for p in .whl_*/"$name.part-$k-of-$n"; do [ -e "$p" ] && parts+=("$p"); done; done
  if [ "${#parts[@]}" -eq "$n" ]; then
    mkdir -p .whl_joined && cat "${parts[@]}" > ".whl_joined/$name.tmp"
    if [ "$(sha256sum < ".whl_joined/$name.tmp" | cut -d' ' -f1)" = "$(cut -d' ' -f1 "${first%.part-1-of-*}.sha256")" ]; then
      mv ".whl_joined/$name.tmp" ".whl_joined/$name"; echo "joined $name from $n parts"
    else rm ".whl_joined/$name.tmp"; echo "error: $name: joined parts do not match its sha256"; fi
  else echo "$name: ${#parts[@]} of $n parts here"; fi
done
for d in .whl .whl_*; do
  if ls "$d"/*.whl >/dev/null 2>&1; then
    python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target .site "$d"/*.whl
  fi
done
export PYTHONPATH=$PWD/.site:$PWD XLA_PYTHON_CLIENT_PREALLOCATE=false
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv > "$OUT/gpu.txt" 2>&1
step() {  # step NAME SECONDS CMD...
  local name=$1 limit=$2; shift 2
  local t0=$SECONDS
  timeout "$limit" "$@" > "$OUT/$name.log" 2>&1
  echo "$name rc=$? ${SECONDS}s-$t0" | tee -a "$OUT/steps.txt"
}
case "${1:-bench}" in
  bench)
    step reward 60 python3 -m irr_jax.cli.main bench reward --out "$OUT/reward.json"
    step encoder 120 python3 -m irr_jax.cli.main bench encoder --out "$OUT/encoder.json"
    MUJOCO_GL=egl step render 150 python3 -m irr_jax.cli.main bench render --envs 1024,4096 --sizes 64,128,224 \
      --out "$OUT/render.json"
    step env 150 python3 -m irr_jax.cli.main bench env --envs 1024,4096,16384 --mujoco-envs 1024,4096 --out "$OUT/env.json"
    ;;
  mini)  # what fits a short remaining device budget: reward, render and env headline numbers
    step reward 50 python3 -m irr_jax.cli.main bench reward --out "$OUT/reward.json"
    MUJOCO_GL=egl step render 100 python3 -m irr_jax.cli.main bench render --envs 4096 --sizes 64,224 --out "$OUT/render.json"
    step env 120 python3 -m irr_jax.cli.main bench env --envs 4096 --mujoco-envs 4096 --out "$OUT/env.json"
    ;;
  learn)  # learner speed, a 200 s training run, brax SAC on the same env, in one call
    step learner 110 python3 -m irr_jax.cli.main bench learner --backend mjx --envs 2048 --batches 4096,8192 --updates 100 \
      --iterations 10 --out "$OUT/learner.json"
    step train $((${TRAIN_BUDGET:-200} + 130)) python3 -m irr_jax.cli.main train --backend mjx --envs 1024 \
      --epochs 1000 --iterations 50 --batch 4096 --utd 8 --eval-every 4 --no-replay-ckpt \
      --time-budget "${TRAIN_BUDGET:-200}" --final-seeds 0,1 --out "$OUT/train"
    step brax 120 python3 scripts/brax_sac_baseline.py --backend mjx --envs 2048 --steps 400000 --batch 4096 \
      --out "$OUT/brax_sac.json"
    rm -rf "$OUT/train/ckpt"
    ;;
  speed)
    step learner 150 python3 -m irr_jax.cli.main bench learner --backend mjx --envs 2048 --batches 4096,8192 \
      --out "$OUT/learner.json"
    step brax 150 python3 scripts/brax_sac_baseline.py --backend mjx --envs 2048 --steps 400000 --batch 4096 \
      --out "$OUT/brax_sac.json"
    step env 150 python3 -m irr_jax.cli.main bench env --envs 1024,4096 --mujoco-envs 1024 --out "$OUT/env.json"
    ;;
  pi0)  # issue 14's one-GPU targets (collect <= 1 min, train <= 5 min, a 50-layout evaluation <= 1 min)
    step pi0 420 python3 scripts/pi0_pipeline.py --out "$OUT/pi0" --time-budget 200 --final-eval --no-progress
    step dagger_eval 150 python3 -m irr_jax.cli.main eval-base --policy visual --checkpoint assets/policies/visual_pi0_dagger \
      --split validation --backend mjx --out "$OUT/dagger_val.json"
    rm -rf "$OUT"/pi0/n*/ckpt
    ;;
  dagger_curve)  # issue 14's data-efficiency curve: the shipped DAgger recipe from N demos (scripts/pi0_dagger_curve.py);
    # the DART demos (90 MB a camera: past the carry) are collected here with the shipped pi_0's seed, both cameras in
    # one pass (--camera both): two runs, one per camera, compile two programs that round differently on the GPU and
    # drift apart within a session (2026-12-22: train-base refused them). Needs PyAV (wheels phase).
    # CURVE_COUNTS (default 25,50,100), CURVE_SEED (the training seed: the seed spread per point) and CURVE_LIMIT
    # (s) set the run; a cut run continues in the next call while the machine is warm (its stages are kept in
    # runs/dagger_curve_sSEED, outside the results tar's scratch directory).
    [ -f data/demos_dart2/meta/info.json ] || step demos 240 python3 -m irr_jax.cli.main demos --out data/demos_dart2 \
      --perturb-rate 0.04 --camera both --overwrite
    step curve "${CURVE_LIMIT:-540}" python3 scripts/pi0_dagger_curve.py --data data/demos_dart2 \
      --counts "${CURVE_COUNTS:-25,50,100}" --seed "${CURVE_SEED:-0}" --out "runs/dagger_curve_s${CURVE_SEED:-0}"
    cp "runs/dagger_curve_s${CURVE_SEED:-0}"/curve.{json,png} "$OUT/" 2>/dev/null
    for d in "runs/dagger_curve_s${CURVE_SEED:-0}"/n*; do
      mkdir -p "$OUT/$(basename "$d")"
      for st in "$d"/d*/; do [ -f "$st/summary.json" ] && cp "$st/summary.json" "$OUT/$(basename "$d")/$(basename "$st").json"; done
    done
    ;;
  wheels)  # only installs the carried wheels into .site (above); for packages past one call's carry, e.g. the dataset
    # writer's pyarrow (55 MB) and PyAV (37 MB) for cp312, which the GPU image lacks: split them with .whl's wheels
    # (python scripts/split_wheels.py --max-mb 28 --out .whl_p .whl/*.whl .whl_arrow/*.whl .whl_av/*.whl), carry
    # .whl_p1, .whl_p2, ... one per call with this phase, back to back while the machine stays warm (idle release
    # 30 s), then the phase that needs them
    python3 -c "import sys; sys.path.insert(0, '.site'); import importlib.util as u; print({m: bool(u.find_spec(m)) for m in ('pyarrow', 'av', 'mujoco', 'brax')})" | tee -a "$OUT/steps.txt"
    ;;
  nearmiss)  # issue 15 on the GPU machine: the 14-category benchmark (100 windows each) generated, rendered and
    # scored with the DAgger pi_0's phi and its banks (carry runs/banks), as on the CPU (docs/benchmarks.md). Its
    # dataset writer needs pyarrow and PyAV, which the GPU image lacks (see the wheels phase): checked first, so a
    # missing one costs a second, not the 136 s that generation took before the writer failed (2026-12-22)
    python3 -c "import pyarrow, av" 2>> "$OUT/steps.txt" || { echo "nearmiss: pyarrow and av must be installed first (wheels phase)" | tee -a "$OUT/steps.txt"; exit 3; }
    for b in dagger_g4 dagger_g4_gate dagger_g4_gate_cal; do [ -f "runs/banks/$b.safetensors" ] || echo "no runs/banks/$b"; done
    step nearmiss "${NEARMISS_LIMIT:-540}" python3 -m irr_jax.cli.main nearmiss --out data/nearmiss100 \
      --per-category "${NEARMISS_PER:-100}" --policy assets/policies/visual_pi0_dagger \
      --bank positive=runs/banks/dagger_g4 --bank gated=runs/banks/dagger_g4_gate \
      --bank calibrated-gated=runs/banks/dagger_g4_gate_cal --report "$OUT/nearmiss_report"
    cp data/nearmiss100/summary.json "$OUT/nearmiss_summary.json" 2>/dev/null
    ;;
  rq2v)  # issue 16 over the visual pi_0 with exportable z_t inputs: the CPU runs' exact recipe (64 envs, 128 k env
    # steps; docs/results/rq2_visual_zt_cpu/queue.sh) on the GPU machine. RQ2V_RUNS holds CONDITION:SEED pairs,
    # CONDITION one of oracle | irr-decision (no gate) | irr-decision-gate | irr-calibrated-gate | irr-graded-gate
    # (eq. 5's score) | irr-unsupervised-gate (eta from pi_0's own unlabelled attempts: docs/results/eta_unsupervised) | vip.
    # RQ2V_BACKEND: mujoco (default: MuJoCo C on the host's cores, the CPU runs' physics, so pi_0 keeps its 0.56) or mjx.
    # The banks come from a carried runs/banks (the CPU's) when present, else are rebuilt here; the calibrated bank
    # is the gated one with the CPU calibration's eta (its committed report), so every machine's runs share it.
    # RQ2V_PARALLEL runs that many at once (processes share the GPU and the cores). A GPU's scale: RQ2V_EPOCHS=200
    # RQ2V_EVAL_EVERY=25 RQ2V_BUFFER=1048576 (1.28 M env steps a run, 10x the CPU recipe's; ~10 min a run).
    export JAX_COMPILATION_CACHE_DIR=$PWD/.jax_cache JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=5
    # pi_0's base evaluation differed between processes on the H100 (20-22/50 on the same layouts): XLA's per-process
    # autotuning and atomics are the usual causes. RQ2V_DETERMINISTIC=1 asks XLA for fixed, deterministic kernels
    # (not yet tried: it may cost speed; compare the runs' base_eval to see whether it makes them agree).
    if [ "${RQ2V_DETERMINISTIC:-0}" = 1 ]; then
      export XLA_FLAGS="${XLA_FLAGS:-} --xla_gpu_deterministic_ops=true --xla_gpu_autotune_level=0"
    fi
    for b in dagger_g4 dagger_g4_gate; do
      if [ -f "runs/banks/$b.safetensors" ]; then
        cp runs/banks/$b.* "$OUT/" && echo "bank $b carried" | tee -a "$OUT/steps.txt"
      else
        gate=""; [ "$b" = dagger_g4_gate ] && gate="--proprio-gate gripper.width"
        step "bank_$b" 120 python3 -m irr_jax.cli.main bank --data assets/demos/pi0_windows \
          --policy assets/policies/visual_pi0_dagger --pooling grid4x4 --eta-leave-out episode $gate --out "$OUT/$b"
      fi
    done
    # the wrist-view detector (issue 41's measured default: max pooling, eta leaving one session out, both gates)
    step bank_wrist_max 120 python3 -m irr_jax.cli.main bank --data assets/demos/pi0_windows_wrist \
      --policy assets/policies/visual_pi0_dagger --pooling max --proprio-gate gripper.width --stillness \
      --out "$OUT/wrist_max"
    python3 - "$OUT" <<'PY'
import json, shutil, sys
from irr_jax.rewards import ReferenceBank
out = sys.argv[1]
# the gated bank with the CPU's calibrated eta (200 labels) and with its unsupervised eta (0 labels), each from its
# committed report, so that every machine's runs share them
for name, rep in (("dagger_g4_gate_cal", "docs/results/rq2_visual_zt_cpu/bank_dagger_g4_gate_cal.report.json"),
                  ("dagger_g4_gate_otsu", "docs/results/eta_unsupervised/bank_dagger_g4_gate_otsu.report.json")):
    ReferenceBank.load(f"{out}/dagger_g4_gate").with_eta([json.load(open(rep))["calibrated"]["eta"]]).save(
        f"{out}/{name}")
    shutil.copy(rep, f"{out}/{name}.report.json")
PY
    rq2v_run() {  # rq2v_run CONDITION SEED
      local extra
      case "$1" in
        oracle) extra="--reward oracle" ;;
        irr-decision) extra="--reward irr-decision --bank $OUT/dagger_g4" ;;
        irr-decision-gate) extra="--reward irr-decision --bank $OUT/dagger_g4_gate" ;;
        irr-calibrated-gate) extra="--reward irr-calibrated --bank $OUT/dagger_g4_gate_cal" ;;
        irr-graded-gate) extra="--reward irr --bank $OUT/dagger_g4_gate" ;;
        irr-unsupervised-gate) extra="--reward irr-calibrated --bank $OUT/dagger_g4_gate_otsu" ;;  # eta: 0 labels
        vip) extra="--reward vip --vip assets/external/vip_dart" ;;
        irr-wrist) extra="--reward irr-decision --bank $OUT/wrist_max" ;;  # the wrist view's y-hat, 0 labels
        *) echo "rq2v: unknown condition $1 (oracle | irr-decision | irr-decision-gate | irr-calibrated-gate |" \
             "irr-unsupervised-gate | irr-graded-gate | vip | irr-wrist)"
           return 2 ;;
      esac
      step "rq2v_$1_s$2" "${RQ2V_LIMIT:-230}" python3 -m irr_jax.cli.main train --backend "${RQ2V_BACKEND:-mujoco}" --base visual \
        --base-checkpoint assets/policies/visual_pi0_dagger --envs 64 --batch 256 --utd 8 --hidden 128,128 \
        --warmup 2000 --init-alpha 0.01 --bound-translation 0.002 --bound-rotation 0 --init-log-std -3 \
        --epochs "${RQ2V_EPOCHS:-20}" --eval-every "${RQ2V_EVAL_EVERY:-10}" --final-seeds 0 --no-replay-ckpt \
        --buffer "${RQ2V_BUFFER:-131072}" --features image \
        --feature-pooling grid2x2 --phi assets/policies/visual_pi0_dagger --seed "$2" $extra \
        --out "$OUT/rq2v/$1_s$2"
    }
    n=0
    for rs in ${RQ2V_RUNS:-oracle:0 irr-decision-gate:0}; do
      rq2v_run "${rs%%:*}" "${rs##*:}" &
      n=$((n + 1))
      if [ "$n" -ge "${RQ2V_PARALLEL:-1}" ]; then wait; n=0; fi
    done
    wait
    nvidia-smi > "$OUT/nvidia_smi_end.txt" 2>&1
    ;;
  scaling)  # issue 18 on a kind with several GPUs: weak scaling of the env and the learner over 1, 2, 4, ... GPUs
    # (MJX, the same per-GPU envs and batch), then two jax.distributed processes, one GPU each, against one process
    # on two GPUs. NVLink multicast stays off (NCCL_NVLS_ENABLE=0: the device library's KINDS.md).
    export NCCL_NVLS_ENABLE=${NCCL_NVLS_ENABLE:-0}
    step scaling "${SCALING_LIMIT:-420}" python3 -m irr_jax.cli.main bench scaling --devices all \
      --per-device-envs "${SCALING_ENVS:-2048}" --per-device-batch "${SCALING_BATCH:-4096}" --out "$OUT/scaling.json"
    step multiprocess 150 python3 -m irr_jax.cli.bench.multiprocess --processes 2 --platform gpu \
      --out "$OUT/multiprocess.json"
    step multiprocess_mjx 240 python3 -m irr_jax.cli.bench.multiprocess --processes 2 --platform gpu \
      --task cube_to_container --per-device-envs 64 --per-device-batch 256 --out "$OUT/multiprocess_mjx.json"
    ;;
  backbone)  # issue 42: the backbone (masked image modelling on rendered scenes), then its linear probes against a
    # random init and the shipped phi. BB_STEPS / BB_BUDGET (s) / BB_BATCH set the run; the weights land in runs/bb
    # (kept between warm calls) and are copied into $RESULTS (the results tar leaves safetensors out)
    step pretrain $((${BB_BUDGET:-300} + 120)) python3 -m irr_jax.cli.main pretrain --out runs/bb --overwrite \
      --steps "${BB_STEPS:-6000}" --batch-scenes "${BB_BATCH:-128}" --time-budget "${BB_BUDGET:-300}" --no-progress
    mkdir -p "$RESULTS/backbone" && cp runs/bb/backbone/* runs/bb/summary.json runs/bb/progress.jsonl "$RESULTS/backbone/"
    cp runs/bb/summary.json runs/bb/progress.jsonl "$OUT/" 2>/dev/null
    step probe 150 python3 -m irr_jax.cli.main probe --backbone runs/bb/backbone --train-scenes 4000 \
      --test-scenes 2000 --out "$OUT/probes.json"
    ;;
  pi0bb)  # issue 42: pi_0 from the 245 demos alone (DART 0.04 at collection, no relabelling), two views, the shipped
    # recipe's round 0 with the gripper weight, on the backbone (runs/bb/backbone) and from random init side by side
    common=(--both-cameras --perturb-rate 0.04 --encoder vit_cell96_p12_medium --relative-perception --relative-control
            --control-noise 0.007 --gripper-weight "${PI0_GRIP:-20}" --batch 64 --lr 5e-4 --epochs "${PI0_EPOCHS:-12}"
            --time-budget "${PI0_BUDGET:-200}" --eval-splits validation100,evaluation200 --no-progress)
    # PI0_BACKBONE: another backbone directory (e.g. a carried CPU-pretrained one); PI0_LIMIT: each run's limit (s)
    limit=${PI0_LIMIT:-$((${PI0_BUDGET:-200} + 330))}
    step pi0bb "$limit" python3 scripts/pi0_pipeline.py --out runs/pi0bb "${common[@]}" \
      --backbone "${PI0_BACKBONE:-runs/bb/backbone}" --encoder-lr-scale "${PI0_ENC_LR:-0.3}" &
    step pi0rand "$limit" python3 scripts/pi0_pipeline.py --out runs/pi0rand "${common[@]}" &
    wait
    for r in pi0bb pi0rand; do
      cp "runs/$r/pipeline.json" "$OUT/$r.json" 2>/dev/null
      mkdir -p "$RESULTS/$r" && cp -r runs/$r/n*/policy "$RESULTS/$r/" 2>/dev/null
    done
    ;;
  train)  # replay ratio utd * batch / envs (16 on the CPU run: 2 * 512 / 64); checkpoints without the replay
    step train $((${TRAIN_BUDGET:-420} + 150)) python3 -m irr_jax.cli.main train --backend mjx \
      --envs "${TRAIN_ENVS:-1024}" --epochs 1000 --iterations "${TRAIN_ITERS:-50}" --batch "${TRAIN_BATCH:-4096}" \
      --utd "${TRAIN_UTD:-4}" --eval-every "${TRAIN_EVAL:-4}" --no-replay-ckpt --time-budget "${TRAIN_BUDGET:-420}" \
      --out "${TRAIN_OUT:-$OUT/train}" ${TRAIN_ARGS:-}
    ;;
esac
tail -n 3 "$OUT"/*.log
