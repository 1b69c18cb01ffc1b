"""Stage `prompts` of dvc.yaml: runs lvdiffusor.jobs.prompts, where the work is."""

from lvdiffusor.jobs.prompts import main

if __name__ == "__main__":
    main()
