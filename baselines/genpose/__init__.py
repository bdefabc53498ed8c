"""A continuous score-diffusion twin of DICArt (GenPose-style) as an apeloop estimator:
``--estimator genpose[:samples=8,steps=18,sampler=ode|sde,keep=0.6,checkpoint=PATH,seed=0]``.

It shares DICArt's trained point encoder and kinematic heads and replaces only the discrete
token diffusion by a continuous one over the parts' poses, so the two differ in nothing else."""
