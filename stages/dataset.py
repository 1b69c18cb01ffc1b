"""Stage `dataset` of dvc.yaml: runs lvdiffusor.jobs.dataset, where the work is."""

from lvdiffusor.jobs.dataset import main

if __name__ == "__main__":
    main()
