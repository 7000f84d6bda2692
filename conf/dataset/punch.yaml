# Sec. 3.3: right-hand punches of one person at three heights, from the CMU boxing excerpt
# (low / middle / high play the paper's very low / low / high). The excerpt ships with the
# package (motionlatent/data/mocap, gzip-compressed); motionlatent.data.mocap_file looks in
# $MOTIONLATENT_MOCAP_DIR first. Another capture: dataset.path=/path/to/take.bvh.
_target_: motionlatent.data.load_punches
path:
  _target_: motionlatent.data.mocap_file
  name: cmu_14_03_excerpt.bvh
hand: right
select: 3
# null: detect the punches and keep the three that differ most in hand height; or give
# half-open frame ranges by label, e.g. {low: [0, 57], middle: [858, 930], high: [60, 155]}.
frame_ranges: null
