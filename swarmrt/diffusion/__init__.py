"""A small conditional DDPM/DDIM over short sequences (paper §III-B): our own, diffuser-style implementation.

* :mod:`swarmrt.diffusion.unet` -- the noise predictor eps_theta(x_k, k, cond[, local]): a temporal U-Net over
  x (B, T, C) with three residual stages; timestep and condition each embedded by a two-layer MLP (64 hidden,
  16 out).
* :mod:`swarmrt.diffusion.ddpm` -- :class:`~swarmrt.diffusion.ddpm.GaussianDiffusion`: the K-step (K = 20)
  noise schedule, the eps-prediction loss, the DDPM ancestral sampler and the DDIM sampler (any number of
  steps, any eta), S samples per condition drawn in one batch -> (B, S, T, C).

Users: :mod:`swarmrt.residual.diffusion` (Delta-hat for the NMPC) and :mod:`swarmrt.predictor.refine`
(refining the coarse trajectory forecast). Importing this package does not import torch; its modules do.
"""
