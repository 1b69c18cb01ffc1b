"""Stage `imagine_text_only` of dvc.yaml: runs lvdiffusor.jobs.imagine_text_only, where the work is."""

from lvdiffusor.jobs.imagine_text_only import main

if __name__ == "__main__":
    main()
