"""Stage `code` of dvc.yaml: runs lvdiffusor.jobs.code, where the work is."""

from lvdiffusor.jobs.code import main

if __name__ == "__main__":
    main()
