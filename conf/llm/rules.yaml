# The embedded rule-based reasoner: answers the two-phase chain-of-thought protocol in JSON,
# reading the items from the request like an LLM would (lvdiffusor.llm.rules).
_target_: lvdiffusor.llm.rules.RulesBackend.from_config   # what this block builds (Hydra instantiate)
name: rules
# Like a chat model's: the text-only layouts (w/o VLM) sample their choices (the root's place,
# gaps, offsets, the order within a column) with a spread of temperature x SPREAD_* of
# lvdiffusor/placement.py; 0 is the deterministic template (diversity_m ~0.01 m). 0.7, a common
# chat default, gives 0.045-0.063 m on the default profile: about half of the full dataset's
# 0.08-0.12 m, as the paper finds LLM-only layouts less diverse. Refinement is not sampled.
temperature: 0.7
seed: 0                 # with the request's text, seeds those choices (both are in the cache key)
max_reasks: 2
cache: replay_or_call   # call | replay (fail on a miss) | replay_or_call
examples: conf/llm/examples   # in-context examples, one per scenario and handedness
workers: 0              # the processes refine and imagine_text_only answer their scenes in (0: one per core); the same answers with any number
