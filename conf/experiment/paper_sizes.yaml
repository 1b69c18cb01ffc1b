# @package _global_
# The paper's training sizes (969, 132, 165, 161), chosen there for GPT-4 and SDXL costs; the
# defaults use 3x for the three small domains (reports/README.md, "Data scaling").
# `dvc exp run -S experiment=paper_sizes`.
domains:
  dinner_vanilla: {sizes: {train: 969}}
  dinner_lefthanded: {sizes: {train: 132}}
  office_vanilla: {sizes: {train: 165}}
  office_lefthanded: {sizes: {train: 161}}
