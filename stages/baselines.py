"""Stage `baselines` of dvc.yaml: runs lvdiffusor.jobs.baselines, where the work is."""

from lvdiffusor.jobs.baselines import main

if __name__ == "__main__":
    main()
