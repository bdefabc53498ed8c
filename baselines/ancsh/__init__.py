"""A-NCSH (Li et al., CVPR 2020) as an apeloop estimator: ``--estimator ancsh[:variant=ancsh|npcs,checkpoint=PATH,seed=0]``."""
