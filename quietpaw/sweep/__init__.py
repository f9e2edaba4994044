"""`quietpaw sweep`: the paper's training grid (Sec. IV-A) as Ray tasks, one per run directory.

`plan` lays out the runs (per terrain and seed: CNCP, CONC, R&C, an Oracle SafeRL run per
evaluation epsilon, an Oracle MORL run per cost weight, and PPO) and estimates their cost;
`tasks` trains them on Ray (each task the `Runner.create` / `Runner.resume` + `learn` of
`quietpaw train`) and evaluates and reports each terrain once its runs have finished;
`status` tells the state of every planned run from its run directory. A run directory is the
task's unit of work and its state, so a rerun of the same sweep skips finished runs and
resumes interrupted ones. Ray is imported only by `tasks`, and only when a sweep runs.
How to run it, locally and on a cluster: docs/sweep.md.
"""
