"""The evaluation harness: Chapter 5 of the thesis redone by physics (issue 13).

For each object, seed and method Algorithm 1 plans once; the handoff is then executed
for every hander rank 1..K_h on that plan (`ExecutionParams.exact_rank`: rank k is the
k-th grasp), and every trial is appended to `DIR/results.jsonl`.

Modules: `spec` (TrialSpec, the protocol), `methods` (thesis, baseline, ablations),
`store` (the JSONL store and the plan files), `trial` (plan one group, run one trial:
the functions the workers run), `runner` (a process pool or a Dask cluster, progress,
resumption), `stats` (Wilson interval, Spearman's rho), `report` (tables and figures,
`docs/evaluation.md`), `render` (the grasp pairs as images), `planning_figures` (thesis
Figs 5.1-5.3: the annealing's cost against its iterations, the plan time against n and
K), `cli` / `report_cli` / `render_cli` / `planning_cli` (`handoff evaluate`, `handoff
report`, `handoff render`, `handoff evaluate-planning`).
"""
