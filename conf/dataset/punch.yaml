# Sec. 3.3: right-hand punches of one person at three heights, from the CMU boxing excerpt
# (low / middle / high play the paper's very low / low / high). The folder of the captures
# is $MOTIONLATENT_MOCAP_DIR, else ../shared/data/mocap next to the repository root
# (motionlatent.data.mocap_dir); a missing file fails naming the path and the variable.
_target_: motionlatent.data.load_punches
path:
  _target_: motionlatent.data.mocap_file
  name: cmu_14_03_excerpt.bvh
hand: right
select: 3
# null: detect the punches and keep the three that differ most in hand height; or give
# half-open frame ranges by label, e.g. {low: [0, 57], middle: [858, 930], high: [60, 155]}.
frame_ranges: null
