"""Every file that dvc.yaml names, in one place: Paths(root, domain) for a domain's files,
DomainReports(folder) for the files of reports/domains/D/ and ReportFiles(folder) for those of
reports/ (the cross-domain report and the studies). Code that reads or writes one of them asks
these classes for its path; no other module spells a file name of dvc.yaml."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from lvdiffusor.names import FULL


@dataclass(frozen=True)
class DomainReports:
    """The files of one domain's reports folder (reports/domains/D/)."""

    folder: Path

    @property
    def imagine(self) -> Path:
        return self.folder / "imagine.json"

    @property
    def detect(self) -> Path:
        return self.folder / "detect.json"

    @property
    def detections_overlay(self) -> Path:
        return self.folder / "detections_overlay.png"

    @property
    def refine(self) -> Path:
        return self.folder / "refine.json"

    @property
    def text_only(self) -> Path:
        return self.folder / "text_only.json"

    @property
    def dataset(self) -> Path:
        """The dataset's statistics (stage dataset)."""
        return self.folder / "dataset.json"

    @property
    def metrics(self) -> Path:
        """Every method's scores over the seeds (stage compare)."""
        return self.folder / "metrics.json"

    @property
    def execution(self) -> Path:
        """The execution's figures (stage execute)."""
        return self.folder / "execution.json"

    @property
    def execution_images(self) -> Path:
        return self.folder / "execution"

    @property
    def figures(self) -> Path:
        return self.folder / "figures"

    @property
    def train(self) -> Path:
        """The folder of the training metrics, one JSON file per variant and seed."""
        return self.folder / "train"


@dataclass(frozen=True)
class ReportFiles:
    """The files of the cross-domain report folder (reports/)."""

    folder: Path

    @classmethod
    def of(cls, root: Path) -> ReportFiles:
        """Returns the report files of the repository at `root` (its reports/ folder)."""
        return cls(Path(root) / "reports")

    @property
    def readme(self) -> Path:
        return self.folder / "README.md"

    @property
    def headline(self) -> Path:
        """The headline metrics (dvc metrics)."""
        return self.folder / "headline.json"

    @property
    def coverage_chart(self) -> Path:
        return self.folder / "coverage.png"

    @property
    def studies(self) -> Path:
        return self.folder / "studies"

    def study(self, name: str) -> Path:
        """Returns the file of a study (`lvd study NAME` writes reports/studies/NAME.json)."""
        return self.studies / f"{name}.json"

    def study_figure(self, name: str) -> Path:
        """Returns the figure of a study that stage report draws (reports/NAME.png)."""
        return self.folder / f"{name}.png"


@dataclass(frozen=True)
class Paths:
    """The files of one domain, as dvc.yaml names them."""

    root: Path
    domain: str

    @property
    def data(self) -> Path:
        return self.root / "data" / self.domain

    @property
    def prompts(self) -> Path:
        return self.data / "prompts.parquet"

    @property
    def images(self) -> Path:
        return self.data / "images"

    @property
    def vlm_truth(self) -> Path:
        return self.data / "vlm_truth.parquet"

    @property
    def detections(self) -> Path:
        return self.data / "detections.parquet"

    @property
    def refined(self) -> Path:
        return self.data / "refined.parquet"

    @property
    def rejections(self) -> Path:
        return self.data / "rejections.parquet"

    @property
    def transcripts(self) -> Path:
        return self.data / "transcripts.jsonl"

    @property
    def text_only(self) -> Path:
        return self.data / "text_only.parquet"

    @property
    def text_only_transcripts(self) -> Path:
        return self.data / "transcripts_text_only.jsonl"

    @property
    def llm_cache(self) -> Path:
        return self.root / "llm_cache" / self.domain

    @property
    def dataset_dir(self) -> Path:
        return self.data / "dataset"

    def dataset(self, variant: str) -> Path:
        return self.dataset_dir / f"{variant}.parquet"

    @property
    def joint_share(self) -> Path:
        """Returns the domain's share of the joint model's training set (stage dataset): the train and
        val scenes of its `full` dataset, in data/joint/, the folder stage `joint` depends on."""
        return self.root / "data" / "joint" / f"{self.domain}.parquet"

    @property
    def joint_domain(self) -> Path:
        """Returns what the joint model needs of the domain beside its data (lvdiffusor.functions.FunctionDomain)."""
        return self.root / "data" / "joint" / f"{self.domain}.json"

    def model(self, variant: str = FULL, seed: int = 0) -> Path:
        """Returns the model file of a dataset variant trained with training seed `seed`."""
        return self.root / "models" / self.domain / variant / f"seed{seed}.pt"

    def train_metrics(self, variant: str, seed: int) -> Path:
        return self.reports / "train" / f"{variant}_seed{seed}.json"

    def loss_curve(self, variant: str, seed: int) -> Path:
        return self.reports / "loss" / f"{variant}_seed{seed}.csv"

    def eval_scores(self, seed: int) -> Path:
        """Returns the per-scene scores of every method with one seed (stage evaluate)."""
        return self.reports / "eval" / f"seed{seed}.json"

    def eval_goals(self, seed: int) -> Path:
        """Returns the goal layouts of every method with one seed (stage evaluate)."""
        return self.data / "eval" / f"goals_seed{seed}.parquet"

    @property
    def benchmark(self) -> Path:
        """Returns the domain's hand-made benchmark layouts (benchmarks/D.json, in git)."""
        return self.root / "benchmarks" / f"{self.domain}.json"

    @property
    def val_set(self) -> Path:
        """Returns the domain's hand-made val layouts (benchmarks/val/D.json, in git), apart from the benchmark."""
        return self.root / "benchmarks" / "val" / f"{self.domain}.json"

    @property
    def reports(self) -> Path:
        return self.root / "reports" / "domains" / self.domain

    @property
    def reports_root(self) -> Path:
        """The folder of the cross-domain report (reports/README.md, reports/coverage.png)."""
        return ReportFiles.of(self.root).folder

    @property
    def domain_reports(self) -> DomainReports:
        return DomainReports(self.reports)

    @property
    def report(self) -> ReportFiles:
        return ReportFiles(self.reports_root)

    @property
    def readme(self) -> Path:
        """The project's README.md, whose marked result blocks stage report rewrites."""
        return self.root / "README.md"


def decisions_record(root: Path) -> Path:
    """Returns the record of the defaults of conf/ that a study or a measurement chose (conf/decisions.yaml)."""
    return Path(root) / "conf" / "decisions.yaml"


def decisions_doc(root: Path) -> Path:
    """Returns docs/decisions.md, the Markdown rendering of decisions_record (reporting/decisions.py)."""
    return Path(root) / "docs" / "decisions.md"


def code_records(root: Path) -> Path:
    """Returns data/code/, where stage `code` writes each stage script's code record (lvdiffusor.jobs.code)."""
    return Path(root) / "data" / "code"


def code_record(root: Path, script: str | Path) -> Path:
    """Returns the code record of stage script `script` (stages/NAME.py -> data/code/NAME.json)."""
    return code_records(root) / f"{Path(script).stem}.json"


@dataclass(frozen=True)
class JointPaths:
    """The files of the joint models (stage `joint`): models/joint/NAME/seedS.pt, where NAME is
    `all` (every domain) or `without_D` (every domain but D, the composition study)."""

    root: Path

    def model(self, name: str, seed: int) -> Path:
        return self.root / "models" / "joint" / name / f"seed{seed}.pt"

    @property
    def models(self) -> Path:
        return self.root / "models" / "joint"

    @property
    def reports(self) -> Path:
        return self.root / "reports" / "joint"

    def train_metrics(self, name: str, seed: int) -> Path:
        return self.reports / "train" / f"{name}_seed{seed}.json"

    def loss_curve(self, name: str, seed: int) -> Path:
        return self.reports / "loss" / f"{name}_seed{seed}.csv"
