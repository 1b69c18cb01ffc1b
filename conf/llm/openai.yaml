# Any OpenAI-compatible chat endpoint (OpenAI, vLLM, Ollama, llama.cpp) through the openai SDK.
name: openai
base_url: https://api.openai.com/v1
model: gpt-4o-mini
api_key_env: OPENAI_API_KEY   # the name of the variable, never the key
timeout: 60.0
max_retries: 3
temperature: 0.0
seed: 0
json_schema: true           # send response_format with the schema; fall back to plain text
max_reasks: 2
cache: replay_or_call
