# The paper's decision (Koch, May, Nüchter et al.; the authors' reference code): the three
# checks with one vote each, every point behind an object given the object's type, the
# object's extent and plane those of its surface echoes; none of the stages added beyond it.
# Use it to put the paper's figures beside ours:
#
#   reflectfilter eval --family all --split test --config configs/paper.yaml
#   reflectfilter eval ../shared/data/3dref --mapping 3dref --config configs/paper.yaml
#   reflectfilter filter SCAN --config configs/paper.yaml
#
# Kept at our values: what adapts the pipeline to the scanner's beam density (the outlier
# radii and cluster tolerances that grow with range, n_object 50), since the reference
# code's fixed 0.1 m radius and 100 points per object find nothing on a Hokuyo that turns in
# 120 lines per half turn (the paper's own glass patch holds ~90 points at 2 m); and the
# surface band's 5 cm and a point behind beyond 10 cm (the QT64 profile widens the band to
# 7.5 cm). See the README, "Defaults: the authors' reference values, and the ones we
# changed".

objects:
  grow: false             # the extent is the rectangle of the surface echoes
  echoless_mirrors: false # objects are found by their surface echoes only
checks:
  vote: majority          # mean intensity factor, ICP, intensity variation: one vote each
  refine_plane: false     # the plane is the one fitted to the surface echoes
  refine_on_surfaces: false
  cue_registered_plane: false
clean:
  vision_cone_margin: 0.05 # the reference's vision cone threshold, 5 cm
behind:
  per_point: false        # every point behind an object takes its type (Algorithm 1, line 10)
  coplanar_panes: false
