# The embedded rule-based reasoner: answers the two-phase chain-of-thought protocol in JSON.
name: rules
max_reasks: 2
cache: replay_or_call   # call | replay (fail on a miss) | replay_or_call
