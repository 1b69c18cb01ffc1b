"""Stage `evaluate` of dvc.yaml: runs lvdiffusor.jobs.evaluate, where the work is."""

from lvdiffusor.jobs.evaluate import main

if __name__ == "__main__":
    main()
