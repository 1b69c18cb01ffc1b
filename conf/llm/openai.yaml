# Any OpenAI-compatible chat endpoint (OpenAI, vLLM, Ollama, llama.cpp, `lvd llm serve`)
# through the openai SDK. For the served reasoner:
#   llm=openai llm.base_url=http://127.0.0.1:8765/v1 llm.model=lvd-rules
_target_: lvdiffusor.llm.client.OpenAIBackend   # what this block builds (Hydra instantiate)
name: openai
base_url: https://api.openai.com/v1
model: gpt-4o-mini
api_key_env: OPENAI_API_KEY   # the name of the variable, never the key (local servers need none)
timeout: 60.0                 # seconds per request
max_retries: 3                # the SDK's retries on connection errors, 429 and 5xx
temperature: 0.0
seed: 0
json_schema: true             # send response_format with the schema; plain text if the server refuses
max_reasks: 2                 # re-asks with the validation error before the scene is rejected
cache: replay_or_call         # call | replay (fail on a miss) | replay_or_call
examples: conf/llm/examples
