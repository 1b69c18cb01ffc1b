"""Stage `imagine` of dvc.yaml: runs lvdiffusor.jobs.imagine, where the work is."""

from lvdiffusor.jobs.imagine import main

if __name__ == "__main__":
    main()
