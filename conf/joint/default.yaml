# One model for many functions (issue 32): stage `joint` trains it once on every domain's `full`
# train split, conditioned on each scene's function (scenario and hand) and workspace size.
# How the network reads the function: film (a scale and a shift per layer) or tokens (extra nodes of
# the graph). Chosen on val: docs/diffusion.md, "One model for many functions" (conf/decisions.yaml).
conditioning: film
function_dim: 64        # width of the function's embedding (one vector per part, one for the workspace)
# How the network reads the user's hand: token (as any part), reflection (a left hand mirrors the frame in
# x, read under the right-handed function) or both (mirrored, and its own token). Chosen on val beside
# the conditioning (docs/diffusion.md).
hand: reflection
# Optimizer steps of a joint model (params.yaml's train block otherwise): chosen on val beside the
# conditioning, within the 30-minute budget of the whole dvc repro.
steps: 2000
# The composition study: a second joint model trained without these domains and scored on them
# (a left-handed desk, for a model that saw left-handed dinners and right-handed desks).
held_out: [office_lefthanded]
held_out_seeds: 1       # the held-out models train with the first this many of `seeds` (null: all): the budget
# A hand-made reference for a held-out domain: the `full` model of this domain (the same scenario,
# the other hand), its goals mirrored in x.
mirror: {office_lefthanded: office_vanilla}
