# The built-in default: one synthetic actor, filmed by three calibrated cameras.
# `jawkit run` processes it end to end; every parameter not named here takes its default
# (see the README's parameter table). Override any value with --set, e.g.
#   jawkit run --set params.bounds.alpha=0.2 --set actors.actor-a.simulate.frames=240
#
# poses: tracking is the real pipeline (video to model). Tracking runs but does not yet meet its
# accuracy targets (see the README), so the default uses the synthetic actor's true poses for the
# model stages (an ablation that skips tracking).
poses: truth

store: .jawkit/store
reports: reports

actors:
  actor-a:
    simulate: {preset: actor-a, frames: 833, seed: 1}
