"""Stage `joint` of dvc.yaml: runs lvdiffusor.jobs.joint, where the work is."""

from lvdiffusor.jobs.joint import main

if __name__ == "__main__":
    main()
