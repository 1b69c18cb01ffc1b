"""Stage `refine` of dvc.yaml: runs lvdiffusor.jobs.refine, where the work is."""

from lvdiffusor.jobs.refine import main

if __name__ == "__main__":
    main()
