# The three synthetic actors side by side: PCA versus NLPCA per actor and k (issue 13).
#   jawkit run --workflow workflows/actors.yaml
# writes reports/<actor>/ for each actor and reports/index.html, the cross-actor comparison:
# per actor and k, which model wins and by how much, and the Fig. 12 histograms of every actor
# overlaid. Unlike the default workflow (`poses: tracking`), the model stages use the actors' true
# poses, so that the three actors are compared on the model alone (no tracking overlays).
poses: truth

store: ../.jawkit/store
reports: ../reports

actors:
  actor-a:
    simulate: {preset: actor-a, frames: 833, seed: 1}
  actor-b:
    simulate: {preset: actor-b, frames: 833, seed: 1}
  actor-c:
    simulate: {preset: actor-c, frames: 833, seed: 1}
