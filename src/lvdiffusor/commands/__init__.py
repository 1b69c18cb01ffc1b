"""Sub-commands of `lvd`, one module each (see lvdiffusor.cli)."""
