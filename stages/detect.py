"""Stage `detect` of dvc.yaml: runs lvdiffusor.jobs.detect, where the work is."""

from lvdiffusor.jobs.detect import main

if __name__ == "__main__":
    main()
