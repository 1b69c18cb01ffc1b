"""Stage `train` of dvc.yaml: runs lvdiffusor.jobs.train, where the work is."""

from lvdiffusor.jobs.train import main

if __name__ == "__main__":
    main()
