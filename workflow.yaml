# The built-in default: one synthetic actor, filmed by three calibrated cameras.
# `jawkit run` processes it end to end; every parameter not named here takes its default
# (see the README's parameter table). Override any value with --set, e.g.
#   jawkit run --set params.bounds.alpha=0.2 --set actors.actor-a.simulate.frames=240
#
# poses: tracking is the real pipeline (video to model): the teeth are tracked in every frame
# and the model is built from the tracked poses. Because the actor is synthetic, its true poses
# measure every stage: the report's tracking section (and `jawkit show tracking_truth`) and the
# rig's error against the truth. `--set poses=truth` is the ablation that skips tracking.
# The cameras film at 1280x720: at 640x360 the masks' boundary noise (1.5 px at 1920) is held
# at 1 px, twice the intended level, and the tracking error doubles (see the README).
poses: tracking

store: .jawkit/store
reports: reports

actors:
  actor-a:
    simulate: {preset: actor-a, frames: 833, seed: 1, size: [1280, 720]}
