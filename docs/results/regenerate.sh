#!/usr/bin/env bash
# Regenerate every measured table the docs include (docs/results/*.md, docs/stability.*).
# Each file starts with its exact command, UTC date, wall time and machine (cloth_env/bench/report.py).
# Usage: bash docs/results/regenerate.sh [NAME ...]   (no NAME: all; names are the case labels below)
# The long benchmarks run in their short form here (--quick / fewer steps); the pages say which.
set -euo pipefail
cd "$(dirname "$0")/../.."
R=docs/results
run() {  # run NAME COMMAND...: skipped unless selected; prints the wall time
    local name=$1; shift
    if [ "${#SELECTED[@]}" -gt 0 ] && [[ ! " ${SELECTED[*]} " =~ " $name " ]]; then return; fi
    local t0=$SECONDS
    echo ">>> $name: $*" >&2
    "$@" > "/tmp/regen_$name.out"
    echo "<<< $name: $((SECONDS - t0)) s" >&2
}
SELECTED=("$@")
# The per-episode evaluation files (--json) of the v1 recipes are not kept in docs/: git has them at
# bb66434. with_stored COMMAND...: copy them to runs/stored/ (once), then run COMMAND.
with_stored() {
    mkdir -p runs/stored
    local f
    for f in $(git ls-tree --name-only bb66434 docs/ | grep -E '_(heldout|own)\.json$'); do
        f=${f#docs/}
        [ -f "runs/stored/$f" ] || git show "bb66434:docs/$f" > "runs/stored/$f"
    done
    "$@"
}
export MPLBACKEND=Agg SDL_VIDEODRIVER=dummy
run kernel     python -m cloth_env.bench.kernel --md $R/kernel.md
run features   python -m cloth_env.bench.features --md $R/features.md
run tearing    python -m cloth_env.bench.tearing --md $R/tearing.md
run baselines  python -m agents.baselines --env-id ClothDrag-v0 --episodes 20 --md $R/baselines.md
run constant   python -m agents.baselines --env-id ClothDrag-v0 --constant --md $R/baselines_constant.md
run baselines_v1 python -m agents.baselines --env-id ClothDrag-v1 --episodes 20 --md $R/baselines_v1.md
run baselines_v1_test python -m agents.baselines --env-id ClothDrag-v1 --variations test --episodes 100 --md $R/baselines_v1_test.md
run v1_design  python -m cloth_env.bench.report --md $R/v1_design.md -- python docs/examples/v1_design.py
run variations_cache python -m cloth_env.bench.report --md $R/variations_cache.md -- python docs/examples/variation_cache.py
run variations_speed python -m cloth_env.bench.report --md $R/variations_throughput.md -- python docs/examples/variation_throughput.py --repeats 5 --steps 100
run envspeed   python -m agents.baselines --env-id ClothDrag-v0 --bench --md $R/baselines_bench.md
run throughput python -m cloth_env.bench.throughput --quick --md $R/throughput.md
run soak       env NUMBA_NUM_THREADS=1 python -m cloth_env.bench.soak --steps 24000 --seed 3000000 --md $R/soak.md
run stability  env NUMBA_NUM_THREADS=1 python -m cloth_env.bench.stability
# (its CSV files and plot go to /tmp: the page shows the table only)
run accuracy   bash -c "NUMBA_NUM_THREADS=1 python -m cloth_env.bench.accuracy --quick --out /tmp/accuracy_quick && cp /tmp/accuracy_quick/accuracy.md $R/accuracy_quick/accuracy.md"
run projective env NUMBA_NUM_THREADS=1 python -m cloth_env.bench.projective --quick --md $R/projective.md
run vs_rev     env NUMBA_NUM_THREADS=1 python -m cloth_env.bench.vs_rev 7 --cpu --md $R/vs_rev.md
# Issue 14: the speed levers, the fast setting's backends, float32, the stiff cloth, the margin.
FAST='{"substep_bound": "spectral", "substep_safety": 0.9, "dtype": "float32"}'
run levers     python -m cloth_env.bench.levers --tree "before lever 3=33c0922" --tree "first lever 3=cadf2a6" --md $R/levers.md
run levers_v1  python -m cloth_env.bench.levers --env-id ClothDrag-v1 --md $R/levers_v1.md
run same_bits  python docs/examples/same_bits.py --against cadf2a6 --md $R/same_bits.md
run stiff      python -m cloth_env.bench.levers --env-id ClothDrag-v1 --repeats 5 --configs "$(cat docs/examples/stiff_configs.json)" --md $R/stiff.md
# On the 2-core AMD EPYC (AVX2) machine:
run stiff_amd   env NUMBA_NUM_THREADS=2 python -m cloth_env.bench.levers --env-id ClothDrag-v1 --repeats 5 --configs "$(cat docs/examples/stiff_configs.json)" --md $R/stiff_amd.md
run stiff50_amd env NUMBA_NUM_THREADS=2 python -m cloth_env.bench.levers --env-id ClothDrag-v1 --repeats 5 --configs "$(cat docs/examples/stiff50_configs.json)" --md $R/stiff50_amd.md
run stiff_limit_amd env NUMBA_NUM_THREADS=2 python -m cloth_env.bench.levers --env-id ClothDrag-v1 --repeats 5 --configs "$(cat docs/examples/stiff_limit_configs.json)" --md $R/stiff_limit_amd.md
run cases_limit env NUMBA_NUM_THREADS=2 python -m cloth_env.bench.stability --cases-only --integrators semi_implicit --bound spectral --safety 0.9 --strain-limit 0.02 --out /tmp/stab --md $R/stability_cases_strain_limit.md
run throughput_fast python -m cloth_env.bench.throughput --backends-only --num-envs 1 4 16 64 --repeats 9 --env-steps 3200 --env-kwargs "$FAST" --md $R/throughput_fast.md
run precision  python -m cloth_env.bench.precision --md $R/precision.md
run cases_fast python -m cloth_env.bench.stability --cases-only --bound spectral --safety 0.9 --integrators semi_implicit verlet rk4 explicit_euler --out /tmp/stab --md $R/stability_cases_fast.md
run cases_s10  python -m cloth_env.bench.stability --cases-only --bound spectral --safety 1.0 --integrators semi_implicit verlet rk4 explicit_euler --out /tmp/stab --md $R/stability_cases_s10.md
# Doc examples: the page shows the script (snippet) and this output.
W="python -m cloth_env.bench.report"
run stage_cost $W --md $R/stage_cost.md -- python docs/examples/stage_cost.py
run drape_basins $W --md $R/drape_basins.md -- python docs/examples/drape_basins.py
run noise_tears $W --md $R/noise_tears.md -- python docs/examples/noise_tears.py
run policy_cost $W --md $R/policy_cost_amd.md -- python docs/examples/policy_cost.py
# These need the local runs (runs/ is not kept): the commands are on the performance and training pages.
run policy_end $W --md $R/policy_end_fast.md -- python docs/examples/policy_end.py runs/diag_def0 runs/ppo_nf0 runs/ppo_nf1 --episodes 20 --env-kwargs substep_bound=spectral substep_safety=0.9 dtype=float32
run policy_end_def $W --md $R/policy_end_def.md -- python docs/examples/policy_end.py runs/diag_def0 runs/ppo_nf0 --episodes 20 --env-kwargs substep_bound=gershgorin substep_safety=0.5 dtype=float64
run eval_curve_nf $W --md $R/eval_curve_nf.md -- python docs/examples/eval_curve.py runs/diag_def0 runs/ppo_nf0 runs/ppo_nf1 --every 2
run eval_curve_nf_1m $W --md $R/eval_curve_nf_1m.md -- python docs/examples/eval_curve.py runs/ppo_nf0 runs/ppo_nf1 --every 3
run update_threads_v0 $W --md $R/update_threads_v0_amd.md -- python docs/examples/train_stats.py runs/thr0_a1 runs/thr0_b1 runs/thr0_a2 runs/thr0_b2
run update_threads $W --md $R/update_threads_amd.md -- python docs/examples/train_stats.py runs/thr_a1 runs/thr_b1 runs/thr_a2 runs/thr_b2
run resdz_stats $W --md $R/ppo_v1_resdz_train_stats.md -- python docs/examples/train_stats.py runs/ppo_v1_resdz_s0 runs/ppo_v1_resdz_s1 runs/ppo_v1_resdz_s2
run drape_shift $W --md $R/drape_shift.md -- python docs/examples/drape_shift.py
run target_predictability $W --md $R/target_predictability.md -- python docs/examples/target_predictability.py
run ex_sim     $W --md $R/simulator_quickstart.md --code -- python docs/examples/simulator_quickstart.py
run ex_env     $W --md $R/env_quickstart.md --code -- python docs/examples/env_quickstart.py
run ex_vec     $W --md $R/vector_quickstart.md --code -- python docs/examples/vector_quickstart.py
run camera     env NUMBA_NUM_THREADS=1 python -m cloth_env.bench.camera --quick --md $R/camera.md
run image_speed $W --md $R/image_throughput.md -- python docs/examples/image_throughput.py
run image_obs  $W --md $R/image_obs.md -- env PYTHONPATH=. python docs/examples/image_obs.py
run ex_integ   $W --md $R/integrators_table.md -- python docs/examples/integrators_table.py
# Stored results of runs that cannot be re-run here (the trained models are gone): tables from their JSON.
run ppo_results python -m agents.evaluate --from-json docs/ppo_results.json --md $R/ppo_results.md
run rllib_eval python -m agents.evaluate --from-json docs/rllib/eval.json --md $R/rllib_eval.md
run soak_fast_total $W --md $R/soak_fast_totals.md -- python docs/examples/soak_totals.py docs/soak/fast_seed_0.log docs/soak/fast_seed_1000000.log
run soak_fast32_total $W --md $R/soak_fast32_totals.md -- python docs/examples/soak_totals.py docs/soak/fast32_seed_0.log docs/soak/fast32_seed_1000000.log
run soak_limit_total $W --md $R/soak_strain_limit_totals.md -- python docs/examples/soak_totals.py docs/soak/strain_limit_seed_0.log docs/soak/strain_limit_seed_1000000.log
run ppo_px     python -m agents.evaluate --from-json docs/ppo_px_results.json --md $R/ppo_px_results.md
run ppo_v1n    python -m agents.evaluate --from-json docs/ppo_v1n_results.json --md $R/ppo_v1n_results.md
run ppo_nf     python -m agents.evaluate --from-json docs/ppo_nf_results.json --md $R/ppo_nf_results.md
for f in ppo_v1_resdz_heldout ppo_v1_resdz_own; do
    run "$f" with_stored python -m agents.evaluate --from-json runs/stored/$f.json --md $R/$f.md
done
run heldout_summary with_stored $W --md $R/heldout_summary.md -- python docs/examples/heldout_summary.py "ppo_v1var: the v1 entry=runs/stored/ppo_v1_heldout.json" "ppo_v1sfkl: + sphere frame, target_kl 0.03=runs/stored/ppo_v1_sfkl_heldout.json" "ppo_v1fsk: + fast setting=runs/stored/ppo_v1_fsk_heldout.json" "ppo_v1fsks: fsk + log_std_init -1.6=runs/stored/ppo_v1_fsks_heldout.json" "ppo_v1fskm: fsk + material observed=runs/stored/ppo_v1_fskm_heldout.json" "ppo_v1fskmv: fskm + velocities observed=runs/stored/ppo_v1_fskmv_heldout.json" "ppo_v1fskmv32: fskmv + 32 cloths=runs/stored/ppo_v1_fskmv32_heldout.json" "ppo_v1fskmvt: fskmv + target observed=runs/stored/ppo_v1_fskmvt_heldout.json" "ppo_v1res: fskmv32 + residual on the plan=runs/stored/ppo_v1_res_heldout.json" "ppo_v1res3: res, log_std_init -3.0=runs/stored/ppo_v1_res3_heldout.json" "ppo_v1resap: res, only after the plan=runs/stored/ppo_v1_resap_heldout.json" "bc_oracle: clone of the oracle (no PPO)=runs/stored/bc_oracle_heldout.json" "ppo_v1bc: resap from the clone=runs/stored/ppo_v1_bc_heldout.json" "ppo_v1reslam: res, gae_lambda 0.99=runs/stored/ppo_v1_reslam_heldout.json" "ppo_v1reslr: resap, learning rate 5e-5=runs/stored/ppo_v1_reslr_heldout.json" "ppo_v1reslr2: resap, learning rate 2e-5=runs/stored/ppo_v1_reslr2_heldout.json" "ppo_v1reslrnk: reslr without target_kl, 25 min=runs/stored/ppo_v1_reslrnk_heldout.json" "ppo_v1_ressc: reslr, residual_scale 0.025=runs/stored/ppo_v1_ressc_heldout.json" "ppo_v1_resdz: reslr, residual_deadzone 0.1=runs/stored/ppo_v1_resdz_heldout.json"
run soak_total $W --md $R/soak_totals.md -- python docs/examples/soak_totals.py docs/soak/seed_0.log docs/soak/seed_1000000.log docs/soak/seed_2000000.log
run per_episode $W --md $R/ppo_per_episode.md -- python docs/examples/ppo_per_episode.py docs/ppo_results.json
# (docs/results/stored/*.md: tables no output file holds, cut from the README at 5c188f8; each header gives its git command)
# The integrators notebook's own (non-small) settings fail on the 8×8 cloth (a forced substep count
# beyond the stability bound), so it is rendered with the tests' small settings.
run nb_integ   env CLOTH_NB_SMALL=1 python docs/render_notebooks.py integrators
run nb_train   python docs/render_notebooks.py training
# Issue 44 (ClothDrag-v2, learning past the plan): the probes, the dataset and the leaderboard from
# the kept run files (runs/ppo_v2*/: args, evaluations, held-out episodes; runs/planner_train/).
run noise_probe_v2 env NUMBA_NUM_THREADS=1 python -m agents.noise_probe --scenes 32 --md $R/noise_probe_v2.md
run teacher_tolerance_v2 env NUMBA_NUM_THREADS=1 python -m agents.teacher tolerance --md $R/teacher_tolerance_v2.md
run dataset_v2 python -m agents.dataset build --planner runs/planner_train/train_00[0-7].npz --workers 1 --overwrite --md $R/dataset_v2.md
run v2_summary python docs/examples/v2_summary.py runs/ppo_v2b_s0/heldout.json runs/ppo_v2scratch2_s0/heldout.json runs/ppo_v2t_s0/heldout.json runs/ppo_v2t_s0/clone/heldout.json --planner-mean 0.669 --md $R/v2_summary.md
run learning_curve_v2 python -m agents.plot_curves runs/ppo_v2b_s0 runs/ppo_v2scratch2_s0 runs/ppo_v2t_s0 --label " on 20 validation scenes" --title "ClothDrag-v2: validation drape score against env-steps" --out docs/learning_curve_v2.png
