"""Stage `compare` of dvc.yaml: runs lvdiffusor.jobs.compare, where the work is."""

from lvdiffusor.jobs.compare import main

if __name__ == "__main__":
    main()
