# @package _global_
# The paper's cases with the paper's own precise tuning and two-period measure (Sec. 3.6), so that
# its numbers stay reproducible beside the default search: tuning=paper objective=paper.
defaults:
  - override /tuning: paper
  - override /objective: paper
name: paper_mode
figures: [sensitivity, tuning]   # Fig. 24's paper-tuning panel
hydra:
  sweeper:
    params:
      +case: case_1,case_2,case_3,case_2_sec2,case_3_sec2
