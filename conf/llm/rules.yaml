# The embedded rule-based reasoner: answers the two-phase chain-of-thought protocol in JSON,
# reading the items from the request like an LLM would (lvdiffusor.llm.rules).
name: rules
max_reasks: 2
cache: replay_or_call   # call | replay (fail on a miss) | replay_or_call
examples: conf/llm/examples   # in-context examples, one per scenario and handedness
