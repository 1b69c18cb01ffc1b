"""Stage `report` of dvc.yaml: runs lvdiffusor.jobs.report, where the work is."""

from lvdiffusor.jobs.report import main

if __name__ == "__main__":
    main()
