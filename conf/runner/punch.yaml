# The punch experiment (Sec. 3.3, Fig. 5; motionlatent.experiments.run_punch). Roles are punch
# labels (the CMU low / middle / high play the paper's very low / low / high): the CP is
# fitted on `representative`, modulated to `modulate_to`, and a new punch interpolated
# between the two of `interpolate`. Each entry of `variants` is one latent space, fitted in
# this order; `main` is reported in the paper's schema and exported.
_target_: motionlatent.experiments.runners.punch_runner
_partial_: true
_convert_: all
main: aligned
representative: middle
modulate_to: [high, low]
interpolate: [middle, high]
held_out_check: true
# How the new punch is read (run_latent_pipeline): the paper's `representative` or
# `conditioned`. On the shipped takes the aligned variant's held-out check is the same for
# both: its 2-punch latent space does not connect the neighbours (interpolated_confidence 0 in
# metrics.json, and a warning).
interpolation: representative
num_neighbours: 10
whole_turns: true
pca_components: [2, 10]
variants:
  # The `model` choice's shared options, latents from `init`.
  gplvm:
    _target_: motionlatent.experiments.PlainVariant
  # + the GPDM dynamics prior (Wang, Fleet & Hertzmann 2008).
  dynamics:
    _target_: motionlatent.experiments.PlainVariant
    prior:
      _target_: motionlatent.gplvm.DynamicsPrior
  # + a kernel back-constraint (Lawrence & Quinonero-Candela 2006).
  back_constrained:
    _target_: motionlatent.experiments.PlainVariant
    back_constraint:
      _target_: motionlatent.gplvm.KernelBackConstraint
  # The paper's staged recipe: eigenmap of the punching arm, GPLVM on it, ordered by height,
  # then a GPLVM on all channels.
  staged:
    _target_: motionlatent.experiments.StagedVariant
  # The staged latents with one shared punch shape, then `model` with its priors.
  aligned:
    _target_: motionlatent.experiments.AlignedVariant
    separation: 0.5
