"""The pipeline's jobs: one module per stage of dvc.yaml (each has `main()`, which stages/<name>.py
calls), and their plumbing: `pipeline` (Paths, stage_main), `tracking` (MLflow), `sharding`,
`stored` (the baselines' goals between stages), `testsets` (the test sets a stage scores).

Jobs read params.yaml, write the files dvc.yaml names, and log to MLflow; the libraries below
(vlm, detect, llm, diffusion, sim, evaluation) do the work and know nothing of files or runs.
"""
