"""The one home of the names the code spells: dataset variants, method keys and their labels, test
sets, scenarios, the LLM's tasks. Values (sizes, rates, which domains run) stay in conf/; file
names are lvdiffusor.jobs.pipeline.Paths'. This module imports nothing of the package."""

from __future__ import annotations

# Dataset variants (docs/ARCHITECTURE.md): the full pipeline (VLM then LLM), raw detections (w/o
# LLM) and the LLM's layouts of object lists (w/o VLM).
FULL, NO_LLM, NO_VLM = "full", "no_llm", "no_vlm"
VARIANTS = (FULL, NO_LLM, NO_VLM)

# Method keys as metrics.json holds them, in the paper's order (ours, ablations, baselines), and
# the names the figures and tables give them.
LABELS = {
    "ours": "Ours",
    "ours_unguided": "Ours (unguided)",
    "ours_t1": "Ours (temperature 1, iid)",
    "ours_no_llm": "Ours w/o LLM",
    "ours_no_vlm": "Ours w/o VLM",
    "ours_joint": "Ours, one model",
    "ours_composed": "Ours, one model, function held out",
    "mirrored": "Mirror domain's model, mirrored (hand-made)",
    "lookup": "Lookup",
    "dallebot": "DALL-E-Bot-style",
    "rand_no_coll": "Rand-No-Coll",
}
OURS, DALLEBOT, RAND_NO_COLL, LOOKUP = "ours", "dallebot", "rand_no_coll", "lookup"
# The baselines that need no model, in the order stage `baselines` draws them.
MODEL_FREE = (DALLEBOT, RAND_NO_COLL)

# Test sets: the pipeline's own test split, and the hand-made layouts of benchmarks/.
PIPELINE, BENCHMARK = "pipeline", "benchmark"
TEST_SETS = {PIPELINE: "the pipeline's test split", BENCHMARK: "the hand-made benchmark"}

# Scenarios (conf/scenario/*.yaml): the kinds of table a domain sets.
DINNER, OFFICE = "dinner", "office"
SCENARIOS = (DINNER, OFFICE)

# The domain of the paper's Table I (marginal KL on DinnerTable, left-handed).
TABLE_ONE_DOMAIN = "dinner_lefthanded"

# The LLM's tasks: refine a detected layout, lay out an object list (w/o VLM), order the objects.
REFINE, LAYOUT, ORDER = "refine", "layout", "order"
LLM_TASKS = (REFINE, LAYOUT, ORDER)


def label(key: str) -> str:
    """Returns the paper's name of a method key (the key itself when unknown)."""
    return LABELS.get(key, key)


def method_order(keys) -> list[str]:
    """Returns method keys in the paper's order (ours, ablations, baselines), unknown ones last."""
    known = [k for k in LABELS if k in keys]
    return known + sorted(k for k in keys if k not in LABELS)

# The studies (`lvd study NAME`; reports/studies/NAME.json): data scaling and the VLM's error rates.
SCALING, ERROR_RATES = "scaling", "error_rates"

# The methods the paper reports (its Table I and coverage figure); the others (Lookup, temperature 1,
# unguided) are ours, and the report keeps them apart where it sets ours against the paper.
PAPER_METHODS = (OURS, "ours_no_llm", "ours_no_vlm", DALLEBOT, RAND_NO_COLL)
