# @package _global_
# The paper's three operating points, model-based PCA with tuning.
name: paper_cases
hydra:
  sweeper:
    params:
      +case: case_1,case_2,case_3
