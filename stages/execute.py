"""Stage `execute` of dvc.yaml: runs lvdiffusor.jobs.execute, where the work is."""

from lvdiffusor.jobs.execute import main

if __name__ == "__main__":
    main()
