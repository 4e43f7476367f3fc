# @package _global_
# The paper's operating points, model-based PCA with tuning. case_3 is A = 0.09 m, mu = 0.3 (Fig. 31);
# case_2_sec2 and case_3_sec2 are the paper's Sec. 3.5 cases 2 and 3 with the grain masses of Sec. 2.2
# (conf/case/case_2_sec2.yaml says why).
name: paper_cases
figures: [sensitivity, tuning]   # Fig. 24 from case 1; its closed loops are in the tables
hydra:
  sweeper:
    params:
      +case: case_1,case_2,case_3,case_2_sec2,case_3_sec2
