"""`lvd bench TARGET`: speed and capacity figures measured on this machine, one module a target
(lvdiffusor.commands.bench lists them), each with `main(argv) -> exit code`; `timer` is their
one clock."""
