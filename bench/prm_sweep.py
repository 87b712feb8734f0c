#!/usr/bin/env python3
"""PRM value linkage (eq. 27) against straight-line linkage on every critic of a
`prm_critics.toml` run: for each variant (TD3, DDPG) and seed, `orchestrator
experiment prm` with the newest checkpoint, both heading samplings (stratified,
random) and a sweep of thresholds; writes prm_sweep.csv (one row per
critic x sampling x threshold, plus each policy's straight-line row) into the run
directory and prints the totals over seeds. Standard library only.

    python3 bench/prm_sweep.py runs/prm-critics [--orchestrator target/release/orchestrator]
"""
import argparse, csv, glob, json, os, subprocess, sys, tempfile

EQ19 = ['env.nav.progress_weight=0', 'env.nav.reward_success=200', 'env.nav.reward_move=-0.3',
        'env.nav.reward_failure=-100', 'env.nav.max_steps=200', 'env.nav.timeout="fail"']
ALGOS = {'variant0': 'td3', 'variant1': 'ddpg'}
THRESHOLDS = [-100, -50, -25, 0, 25, 50, 75, 100, 150]


def prm(orch, seed, algo, ckpt, sampling, threshold, scratch):
    cfg = os.path.join(scratch, f'{sampling}_{threshold}.toml')
    with open(cfg, 'w') as f:
        f.write(f'queries = 20\nquery_seed = 1000\n[linkage]\nthreshold = {float(threshold)}\nsampling = "{sampling}"\n')
    args = [orch, 'experiment', 'prm', '--scene', '2', '--seed', str(seed), '--config', cfg, '--checkpoint', ckpt,
            '--out', os.path.join(scratch, 'out'), '--json']
    for s in EQ19 + [f'algo.kind="{algo}"']:
        args += ['--set', s]
    out = subprocess.run(args, capture_output=True, text=True, env={**os.environ, 'RUST_BACKTRACE': '0'})
    if out.returncode != 0:
        sys.exit(f'{" ".join(args)}\n{out.stderr[-2000:]}')
    return json.loads(out.stdout.strip().splitlines()[-1])['results']


def row(algo, seed, sampling, threshold, x):
    return dict(algo=algo, seed=seed, strategy=x['strategy'], sampling=sampling, threshold=threshold,
                edges=x['edges'], paths=x['paths_found'], mean_path_m=round(x['mean_path_length'], 2),
                hops=x['hops'], hop_ok=x['hop_successes'], goals=x['goals_reached'],
                build_ms=round(1000 * x['build_seconds'], 1), query_ms=round(1000 * x['query_seconds'], 1))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('run_dir')
    ap.add_argument('--orchestrator', default='target/release/orchestrator')
    a = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        for seed_dir in sorted(d for d in glob.glob(os.path.join(a.run_dir, 'seed*')) if os.path.isdir(d)):
            seed = int(os.path.basename(seed_dir)[4:])
            for variant, algo in ALGOS.items():
                ckpts = sorted(glob.glob(os.path.join(seed_dir, variant, 'checkpoints', '*.safetensors')),
                               key=lambda p: int(os.path.basename(p).split('.')[0]))
                if not ckpts:
                    sys.exit(f'{seed_dir}/{variant}: no checkpoint')
                for sampling in ['stratified', 'random']:
                    for t in THRESHOLDS:
                        for x in prm(a.orchestrator, seed, algo, ckpts[-1], sampling, t, scratch):
                            if x['strategy'] == 'value-linkage':
                                rows.append(row(algo, seed, sampling, t, x))
                            elif sampling == 'stratified' and t == THRESHOLDS[0]:
                                rows.append(row(algo, seed, '-', '-', x))
    path = os.path.join(a.run_dir, 'prm_sweep.csv')
    with open(path, 'w', newline='') as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f'{len(rows)} rows in {path}')
    totals = {}
    for r in rows:
        k = (r['algo'], r['strategy'], r['sampling'], r['threshold'])
        g, n = totals.get(k, (0, 0))
        totals[k] = (g + r['goals'], n + r['paths'])
    for k, (g, n) in sorted(totals.items(), key=str):
        print(*k, f'goals {g}', f'paths {n}')


if __name__ == '__main__':
    main()
